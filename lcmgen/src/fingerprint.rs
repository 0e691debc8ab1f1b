//! lcm-gen-compatible fingerprints: the base hash over member names, primitive type names and
//! dimensions (lcmgen.c), then the recursive rotate-and-add over member struct types that the
//! generated code performs (a type already on the path contributes 0).

use crate::schema::{Dim, MemberType, StructDef, TypeDb};

/// One step of lcm-gen's hash: `v = ((v << 8) ^ (v >> 55)) + c`, on a signed 64-bit `v`
/// (arithmetic shift) and a signed `char` `c`.
fn update(v: i64, c: i8) -> i64 {
    (v.wrapping_shl(8) ^ (v >> 55)).wrapping_add(i64::from(c))
}

fn update_str(mut v: i64, s: &str) -> i64 {
    // strlen passed through a `char` parameter: truncated to 8 bits, signed
    v = update(v, s.len() as u8 as i8);
    for b in s.bytes() {
        v = update(v, b as i8);
    }
    v
}

/// lcm-gen's `lcm_struct_hash`: the struct name is NOT hashed, nor are names of member
/// struct types; constants do not count.
pub(crate) fn base_hash(s: &StructDef) -> u64 {
    let mut v: i64 = 0x1234_5678;
    for m in &s.members {
        v = update_str(v, &m.name);
        if let MemberType::Prim(p) = &m.ty {
            v = update_str(v, p.lcm_name());
        }
        v = update(v, m.dims.len() as u8 as i8);
        for d in &m.dims {
            match d {
                Dim::Const { raw, .. } => {
                    v = update(v, 0);
                    v = update_str(v, raw);
                }
                Dim::Var { member, .. } => {
                    v = update(v, 1);
                    v = update_str(v, member);
                }
            }
        }
    }
    v as u64
}

/// `_get_hash_recursive(parents)` of the generated code: base hash plus the recursive hashes
/// of all struct-typed members (once per member), rotated left by one.
pub(crate) fn recursive_hash(db: &TypeDb, idx: usize, parents: &mut Vec<usize>) -> u64 {
    if parents.contains(&idx) {
        return 0;
    }
    let s = &db.structs()[idx];
    parents.push(idx);
    let mut h = s.base_hash;
    for m in &s.members {
        if let MemberType::Struct(t) = &m.ty {
            if let Some(j) = db.index_of(t) {
                h = h.wrapping_add(recursive_hash(db, j, parents));
            }
        }
    }
    parents.pop();
    h.rotate_left(1)
}

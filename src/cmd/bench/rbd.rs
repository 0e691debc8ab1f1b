//! `spine bench rbd`: the rigid-body algorithms of `spine_sim::rbd` (RNEA, CRBA, ABA) in
//! ns per call on URDF arms, against pinocchio's C++ in the same run (bench/pinocchio.cpp,
//! built here with g++ -O3 against PyPI's `pin` wheel in target/py-rbd); and a URDF arm's
//! real-time factor in the simulated driver's plant (1 kHz control, 4 RK4 substeps)
//! against MuJoCo (PyPI `mujoco`, bench/mujoco_rtf.py: visuals, collisions and contacts
//! off, RK4 at the same 0.25 ms step, timed with `mujoco.rollout`).
//!
//! The arms: config/robots/ur5e (6 joints), and example-robot-data's UR5 (6) and xArm7 (7)
//! when target/py-rbd has them. Both sides cycle through 64 pseudo-random states; figures
//! are best of `--reps` repetitions of `--law-iters` calls.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
use spine_bench_harness::{batches, best, highest, timed};
use spine_sim::rbd::{aba, crba, rnea, Data};
use spine_sim::rigid_plant::RigidBodyPlant;
use spine_sim::{ActuatorCommand, SimPlant};
use spine_urdf::{Robot, Selection};

use super::{emit, r3, BenchArgs};

/// target/py-rbd: the venv the test set-up makes (scripts/deps.sh).
fn venv() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/py-rbd")
}

fn python() -> PathBuf {
    venv().join("bin/python")
}

/// The wheel's prefix (headers, libraries, example-robot-data), from the venv's Python.
fn cmeel_prefix() -> Result<PathBuf> {
    let out = Command::new(python())
        .args(["-c", "import sysconfig; print(sysconfig.get_paths()['purelib'] + '/cmeel.prefix')"])
        .output()
        .context("target/py-rbd/bin/python (run `bash scripts/test.sh` once, or scripts/deps.sh's spine_rbd_venv)")?;
    if !out.status.success() {
        bail!(
            "target/py-rbd's Python failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

/// Installs what the C++ build and MuJoCo need into the venv, when missing.
fn ensure_packages() -> Result<()> {
    let check = "import mujoco, os, sysconfig; p = sysconfig.get_paths()['purelib'] + '/cmeel.prefix/include/'; \
                 assert os.path.isdir(p + 'eigen3') and os.path.isdir(p + 'urdfdom_headers')";
    let ok = Command::new(python())
        .args(["-c", check])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Ok(());
    }
    eprintln!("bench: installing mujoco, cmeel-eigen and cmeel-urdfdom-headers into target/py-rbd");
    let st = Command::new(venv().join("bin/pip"))
        .args([
            "install",
            "-q",
            "mujoco",
            "cmeel-eigen",
            "cmeel-urdfdom-headers",
        ])
        .status()
        .context("pip")?;
    if !st.success() {
        bail!("pip install mujoco cmeel-eigen cmeel-urdfdom-headers failed");
    }
    Ok(())
}

/// Builds bench/pinocchio.cpp with the wheel's CMake defines.
fn build_pinocchio(prefix: &Path, out: &Path) -> Result<()> {
    let inc = prefix.join("include");
    let lib = prefix.join("lib");
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("bench/pinocchio.cpp");
    let st = Command::new("g++")
        .args(["-O3", "-std=c++17", "-DNDEBUG"])
        .args([
            "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
            "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
            "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
            "-DBOOST_FUSION_INVOKE_MAX_ARITY=12",
            "-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
        ])
        .arg(format!("-I{}", inc.display()))
        .arg(format!("-I{}", inc.join("eigen3").display()))
        .arg(format!("-I{}", inc.join("urdfdom_headers").display()))
        .arg(format!("-I{}", inc.join("urdfdom").display()))
        .arg(&src)
        .arg("-o")
        .arg(out)
        .arg(format!("-L{}", lib.display()))
        .args([
            "-lpinocchio_default",
            "-lpinocchio_parsers",
            "-lboost_filesystem",
            "-lurdfdom_model",
            "-lconsole_bridge",
        ])
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .status()
        .context("g++")?;
    if !st.success() {
        bail!("g++ failed on {}", src.display());
    }
    Ok(())
}

/// The arms: (label, URDF).
fn arms(prefix: Option<&Path>) -> Vec<(String, PathBuf)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut v = vec![(
        "ur5e".to_string(),
        root.join("config/robots/ur5e/ur5e.urdf"),
    )];
    if let Some(p) = prefix {
        let erd = p.join("share/example-robot-data/robots");
        for (label, rel) in [
            (
                "ur5 (example-robot-data)",
                "ur_description/urdf/ur5_robot.urdf",
            ),
            (
                "xarm7 (example-robot-data)",
                "xarm_description/urdf/xarm7.urdf",
            ),
        ] {
            if erd.join(rel).is_file() {
                v.push((label.to_string(), erd.join(rel)));
            }
        }
    }
    v
}

/// ns per call of RNEA, CRBA and ABA, best of the repetitions.
fn time_spine(robot: &Robot, iters: usize, reps: usize) -> [f64; 3] {
    let model = &robot.model;
    let n = model.dof();
    let mut data = Data::new(model);
    // 64 states from a fixed sequence, as the C++ side
    let mut seed = 12345u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let states: Vec<[Vec<f64>; 3]> = (0..64)
        .map(|_| {
            [
                (0..n).map(|_| 3.0 * next()).collect(),
                (0..n).map(|_| next()).collect(),
                (0..n).map(|_| next()).collect(),
            ]
        })
        .collect();
    let mut sink = 0.0;
    let mut run = |which: usize| {
        let v = batches(iters / 10, iters, reps, |k| {
            let [q, v, a] = &states[k & 63];
            sink += match which {
                0 => rnea(model, &mut data, q, v, a).map_or(0.0, |t| t[0]),
                1 => crba(model, &mut data, q).map_or(0.0, |m| m[(0, 0)]),
                _ => aba(model, &mut data, q, v, a).map_or(0.0, |t| t[0]),
            };
        });
        best(&v)
    };
    let out = [run(0), run(1), run(2)];
    black_box(sink);
    out
}

/// The arm's real-time factor in [`RigidBodyPlant`], best of `reps` runs of `sim_s`.
fn spine_rtf(robot: &Robot, sim_s: f64, reps: usize) -> Result<f64> {
    let n = robot.dof();
    let steps = (sim_s / 1e-3) as usize;
    let mut rtfs = Vec::with_capacity(reps);
    for _ in 0..reps {
        let mut plant = RigidBodyPlant::new(robot.name(), robot.dynamics()).with_substeps(4);
        plant.reset(&vec![0.1; n], &vec![0.0; n])?;
        let cmd = ActuatorCommand::Torque(vec![0.0; n]);
        let (r, t) = timed(|| -> Result<()> {
            for _ in 0..steps {
                plant.step(black_box(&cmd), 1e-3)?;
            }
            Ok(())
        });
        r?;
        black_box(plant.q());
        // wall time, as MuJoCo's side is timed
        rtfs.push(sim_s / t.wall_s);
    }
    Ok(highest(&rtfs))
}

pub(super) fn run(a: &BenchArgs) -> Result<()> {
    let prefix = match ensure_packages().and_then(|()| cmeel_prefix()) {
        Ok(p) => Some(p),
        Err(e) => {
            eprintln!("bench: rbd: no pinocchio/MuJoCo baseline ({e:#}); spine's figures only");
            None
        }
    };
    let dir = super::BuildDir::new()?;
    let pin_bin = dir.0.join("pinocchio-bench");
    let have_pin = match &prefix {
        Some(p) => build_pinocchio(p, &pin_bin)
            .map_err(|e| eprintln!("bench: rbd: {e:#}"))
            .is_ok(),
        None => false,
    };
    let iters = a.law_iters;
    for (label, urdf) in arms(prefix.as_deref()) {
        let robot = Robot::load(&urdf, &Selection::default())?;
        let ours = time_spine(&robot, iters, a.reps);
        let theirs: Option<Value> = if have_pin {
            let out = Command::new(&pin_bin)
                .arg(&urdf)
                .arg(iters.to_string())
                .arg(a.reps.to_string())
                .output()
                .context("pinocchio bench")?;
            serde_json::from_slice(&out.stdout).ok()
        } else {
            None
        };
        for (i, algo) in ["rnea", "crba", "aba"].iter().enumerate() {
            let baseline = theirs
                .as_ref()
                .and_then(|t| t[format!("{algo}_ns")].as_f64());
            emit(&json!({
                "bench": "rbd",
                "case": format!("{label} {algo} ({} joints)", robot.dof()),
                "unit": "ns",
                "spine": r3(ours[i]),
                "baseline_name": "pinocchio C++ (g++ -O3, PyPI wheel)",
                "baseline": baseline.map(r3),
                "ratio": baseline.map(|b| r3(ours[i] / b)),
                "goal": "<= 1.0",
                "met": baseline.map(|b| ours[i] <= b),
            }))?;
        }
        let rtf = spine_rtf(&robot, a.sim_s.min(20.0), a.reps.min(5))?;
        let mujoco = match &prefix {
            Some(_) => mujoco_rtf(&urdf, a.sim_s.min(20.0), a.reps.min(5)),
            None => None,
        };
        emit(&json!({
            "bench": "rbd",
            "case": format!("{label} real-time factor, 1 kHz x 4 RK4 substeps"),
            "unit": "x real time",
            "spine": r3(rtf),
            "baseline_name": "MuJoCo rollout, RK4 0.25 ms, no contacts",
            "baseline": mujoco.map(r3),
            "ratio": mujoco.map(|m| r3(rtf / m)),
            "goal": ">= 2.0",
            "met": mujoco.map(|m| rtf >= 2.0 * m),
        }))?;
    }
    Ok(())
}

/// MuJoCo's real-time factor on `urdf` (bench/mujoco_rtf.py), `None` when it fails.
fn mujoco_rtf(urdf: &Path, sim_s: f64, reps: usize) -> Option<f64> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("bench/mujoco_rtf.py");
    let out = Command::new(python())
        .arg(script)
        .arg(urdf)
        .arg(sim_s.to_string())
        .arg(reps.to_string())
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!(
            "bench: rbd: mujoco: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
        return None;
    }
    let v: Value = serde_json::from_slice(&out.stdout).ok()?;
    v["rtf"].as_f64()
}

//! Tokenizer for the LCM type language: words, punctuation and comments, each with its
//! 1-based line and column.

/// What kind of token this is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    /// Identifier, dotted type name or literal (`pkg.t`, `-0x10`, `1.5e3`).
    Word,
    /// One of `{ } [ ] ; , =` (and any other single symbol).
    Punct,
    /// `// ...` or `/* ... */`, text without the comment markers.
    Comment,
}

#[derive(Clone, Debug)]
pub(crate) struct Token {
    pub kind: Kind,
    pub text: String,
    pub line: usize,
    pub col: usize,
    /// Line on which the token ends (differs from `line` for block comments).
    pub end_line: usize,
}

fn is_word_char(c: char) -> bool {
    c.is_alphanumeric() || matches!(c, '_' | '.' | '-')
}

/// A word token of `chars`, starting at `line`, `col`.
fn word(chars: &[char], line: usize, col: usize) -> Token {
    Token {
        kind: Kind::Word,
        text: chars.iter().collect(),
        line,
        col,
        end_line: line,
    }
}

/// Splits `src` into tokens. Fails (with line, col) only on an unterminated block comment.
pub(crate) fn tokenize(src: &str) -> Result<Vec<Token>, (usize, usize, String)> {
    let chars: Vec<char> = src.chars().collect();
    let mut toks = Vec::new();
    let (mut i, mut line, mut col) = (0usize, 1usize, 1usize);
    while i < chars.len() {
        let c = chars[i];
        if c == '\n' {
            i += 1;
            line += 1;
            col = 1;
            continue;
        }
        if c.is_whitespace() {
            i += 1;
            col += 1;
            continue;
        }
        let (tl, tc) = (line, col);
        if c == '/' && chars.get(i + 1) == Some(&'/') {
            let start = i + 2;
            let mut j = start;
            while j < chars.len() && chars[j] != '\n' {
                j += 1;
            }
            let text: String = chars[start..j].iter().collect();
            let text = text.trim_start_matches('/').trim().to_string();
            col += j - i;
            i = j;
            toks.push(Token {
                kind: Kind::Comment,
                text,
                line: tl,
                col: tc,
                end_line: tl,
            });
            continue;
        }
        if c == '/' && chars.get(i + 1) == Some(&'*') {
            let mut j = i + 2;
            let (mut l, mut cc) = (line, col + 2);
            let mut closed = false;
            while j < chars.len() {
                if chars[j] == '*' && chars.get(j + 1) == Some(&'/') {
                    closed = true;
                    break;
                }
                if chars[j] == '\n' {
                    l += 1;
                    cc = 1;
                } else {
                    cc += 1;
                }
                j += 1;
            }
            if !closed {
                return Err((tl, tc, "unterminated /* comment".to_string()));
            }
            let body: String = chars[i + 2..j].iter().collect();
            let text = body
                .lines()
                .map(|ln| {
                    let t = ln.trim();
                    let t = t.trim_start_matches('*');
                    t.strip_prefix(' ').unwrap_or(t).trim_end()
                })
                .collect::<Vec<_>>()
                .join("\n")
                .trim()
                .to_string();
            i = j + 2;
            line = l;
            col = cc + 2;
            toks.push(Token {
                kind: Kind::Comment,
                text,
                line: tl,
                col: tc,
                end_line: l,
            });
            continue;
        }
        if is_word_char(c) {
            let mut j = i;
            while j < chars.len() {
                let d = chars[j];
                // allow an exponent sign inside numeric literals: 1e+5
                let exp_sign = d == '+'
                    && j > i
                    && matches!(chars[j - 1], 'e' | 'E')
                    && (chars[i].is_ascii_digit() || chars[i] == '-' || chars[i] == '.');
                if is_word_char(d) || exp_sign {
                    j += 1;
                } else {
                    break;
                }
            }
            toks.push(word(&chars[i..j], tl, tc));
            col += j - i;
            i = j;
            continue;
        }
        // a literal '+' sign before a number (`+5`) is glued to the number
        if c == '+' && chars.get(i + 1).is_some_and(|d| d.is_ascii_digit()) {
            let mut j = i + 1;
            while j < chars.len() && (is_word_char(chars[j])) {
                j += 1;
            }
            toks.push(word(&chars[i..j], tl, tc));
            col += j - i;
            i = j;
            continue;
        }
        toks.push(Token {
            kind: Kind::Punct,
            text: c.to_string(),
            line: tl,
            col: tc,
            end_line: tl,
        });
        i += 1;
        col += 1;
    }
    Ok(toks)
}

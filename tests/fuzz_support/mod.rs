//! What the bounded fuzz tests (`fuzz_readers`, `fuzz_c_api`) share: the case count, a seeded
//! RNG, a panic hook that records a case's panic (message and place) instead of printing it, a
//! watchdog that ends the process on a hung case (naming it), and a text mutator.
#![allow(dead_code)]

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Once};
use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::{Rng as _, SeedableRng};

/// Cases per target: `LGEKF_FUZZ_CASES` if set, else `default`.
pub fn cases(default: usize) -> usize {
    std::env::var("LGEKF_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// Deterministic (seeded), so that a failing case reproduces from its number.
pub struct Rng(StdRng);

impl Rng {
    /// A generator from a fixed seed, mixed with `LGEKF_FUZZ_SEED` when set (another run of
    /// cases; the default 0 is the CI run).
    pub fn new(seed: u64) -> Rng {
        let extra: u64 = std::env::var("LGEKF_FUZZ_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        Rng(StdRng::seed_from_u64(
            seed ^ extra.wrapping_mul(0x9E37_79B9_7F4A_7C15),
        ))
    }
    /// 64 random bits.
    pub fn next(&mut self) -> u64 {
        self.0.gen()
    }
    /// Uniform in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        self.0.gen_range(0..n.max(1))
    }
    /// True with probability `1/n`.
    pub fn one_in(&mut self, n: usize) -> bool {
        self.below(n) == 0
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.0.gen()
    }
    /// One element of `items`.
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

thread_local! {
    /// Set while a fuzz case runs on this thread: its panic is recorded here, not printed.
    static CAUGHT: RefCell<Option<Option<String>>> = const { RefCell::new(None) };
}

/// Runs `f` as one fuzz case: `Err(message at place)` if it panicked. The panic is not printed
/// (100 000 cases would flood the log); panics outside a case (the test's own asserts) print as
/// usual.
pub fn run_case<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let recorded = CAUGHT.with(|c| {
                let mut c = c.borrow_mut();
                match c.as_mut() {
                    Some(slot) => {
                        let msg = info
                            .payload()
                            .downcast_ref::<&str>()
                            .map(|s| s.to_string())
                            .or_else(|| info.payload().downcast_ref::<String>().cloned())
                            .unwrap_or_default();
                        let at = info
                            .location()
                            .map(|l| format!("{}:{}", l.file(), l.line()))
                            .unwrap_or_default();
                        *slot = Some(format!("{msg} at {at}"));
                        true
                    }
                    None => false,
                }
            });
            if !recorded {
                default(info);
            }
        }));
    });
    CAUGHT.with(|c| *c.borrow_mut() = Some(None));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    let message = CAUGHT.with(|c| c.borrow_mut().take()).flatten();
    result.map_err(|_| message.unwrap_or_else(|| "panicked".into()))
}

/// Ends the process when one case runs longer than `limit` (a hang cannot be caught): prints the
/// case's description first. `start(what)` marks the start of a case, `stop()` its end.
pub struct Watchdog {
    shared: Arc<(Mutex<String>, AtomicU64, AtomicBool)>,
    epoch: Instant,
}

impl Watchdog {
    /// A watchdog thread for the current test, polling every 50 ms.
    pub fn new(test: &'static str, limit: Duration) -> Watchdog {
        let shared = Arc::new((
            Mutex::new(String::new()),
            AtomicU64::new(0),
            AtomicBool::new(false),
        ));
        let epoch = Instant::now();
        let s = shared.clone();
        std::thread::spawn(move || loop {
            std::thread::sleep(Duration::from_millis(50));
            if Arc::strong_count(&s) == 1 {
                return;
            }
            let started = s.1.load(Ordering::Acquire);
            if s.2.load(Ordering::Acquire) {
                let now = epoch.elapsed().as_micros() as u64;
                if now.saturating_sub(started) > limit.as_micros() as u64 {
                    let what = s.0.lock().map(|w| w.clone()).unwrap_or_default();
                    eprintln!("{test}: hung for more than {limit:?} in {what}");
                    std::process::exit(101);
                }
            }
        });
        Watchdog { shared, epoch }
    }
    /// Marks the start of the case described by `what`.
    pub fn start(&self, what: impl FnOnce() -> String) {
        if let Ok(mut w) = self.shared.0.lock() {
            *w = what();
        }
        self.shared
            .1
            .store(self.epoch.elapsed().as_micros() as u64, Ordering::Release);
        self.shared.2.store(true, Ordering::Release);
    }
    /// Adds to the current case's description (what it is about to do).
    pub fn note(&self, what: &str) {
        if let Ok(mut w) = self.shared.0.lock() {
            w.push_str("; now ");
            w.push_str(what);
        }
    }
    /// Marks the end of the current case.
    pub fn stop(&self) {
        self.shared.2.store(false, Ordering::Release);
    }
}

/// Numbers a reader must survive in place of any number of its input.
pub const EXTREME_NUMBERS: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "Infinity",
    "1e308",
    "-1e308",
    "1e309",
    "1.7976931348623157e308",
    "2.2250738585072014e-308",
    "4.9e-324",
    "1e-320",
    "1e300",
    "-1e300",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "99999999999999999999999",
    "2147483648",
    "1e10",
    "1e6",
    "65536",
    "1000000000",
    "0x10",
    "1.",
    ".",
    "-",
    "+",
    "e5",
    "1e",
    "",
    "1,5",
];

/// Bytes the mutator writes: what the text formats are made of, plus a few outsiders.
const ALPHABET: &[u8] = b"0123456789.-+eE \t\n\r\"'<>/=:,;{}[]()#!xyzXYZabc_\\\0\x7f";

/// A text format's mutator: byte edits, number tokens replaced by [`EXTREME_NUMBERS`], line
/// deletions, duplications and swaps, truncation, and lines spliced in from other seeds.
pub fn mutate(rng: &mut Rng, seed: &[u8], others: &[Vec<u8>]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + rng.below(3) {
        if b.is_empty() {
            b.extend_from_slice(others[rng.below(others.len())].as_slice());
        }
        let len = b.len();
        match rng.below(12) {
            // A few bytes replaced, from the format's alphabet or any value.
            0 | 1 => {
                for _ in 0..1 + rng.below(8) {
                    let i = rng.below(len);
                    b[i] = if rng.one_in(4) {
                        rng.next() as u8
                    } else {
                        *rng.pick(ALPHABET)
                    };
                }
            }
            // A number token replaced by an extreme one (several times in one case: 2, 3).
            2..=4 => {
                for _ in 0..1 + rng.below(3) {
                    replace_number(rng, &mut b);
                }
            }
            // A line deleted.
            5 => {
                let (s, e) = line_at(&b, rng.below(len));
                b.drain(s..e);
            }
            // A line duplicated (repeated up to 3 times).
            6 => {
                let (s, e) = line_at(&b, rng.below(len));
                let line = b[s..e].to_vec();
                for _ in 0..1 + rng.below(3) {
                    b.splice(s..s, line.iter().copied());
                }
            }
            // Two lines swapped (the later one moved before the earlier).
            7 => {
                let (s1, e1) = line_at(&b, rng.below(len));
                let (s2, e2) = line_at(&b, rng.below(len));
                if e1 <= s2 {
                    let second = b[s2..e2].to_vec();
                    b.drain(s2..e2);
                    b.splice(s1..s1, second);
                }
            }
            // Truncation.
            8 => b.truncate(rng.below(len + 1)),
            // A range deleted.
            9 => {
                let s = rng.below(len);
                let e = (s + 1 + rng.below(64)).min(len);
                b.drain(s..e);
            }
            // A line of another seed (or of this one) spliced in.
            10 => {
                let other = &others[rng.below(others.len())];
                if !other.is_empty() {
                    let (s, e) = line_at(other, rng.below(other.len()));
                    let at = line_at(&b, rng.below(len)).0;
                    b.splice(at..at, other[s..e].iter().copied());
                }
            }
            // A word replaced by another word of the same text (names, keywords).
            _ => {
                let (s, e) = word_at(&b, rng.below(len));
                let from = rng.below(len);
                let (s2, e2) = word_at(&b, from);
                let w = b[s2..e2].to_vec();
                b.splice(s..e, w);
            }
        }
    }
    b
}

fn line_at(b: &[u8], i: usize) -> (usize, usize) {
    let i = i.min(b.len());
    let s = b[..i]
        .iter()
        .rposition(|&c| c == b'\n')
        .map_or(0, |p| p + 1);
    let e = b[i..]
        .iter()
        .position(|&c| c == b'\n')
        .map_or(b.len(), |p| i + p + 1);
    (s, e)
}

fn is_word(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_' || c == b'.' || c == b'-' || c == b'+'
}

fn word_at(b: &[u8], i: usize) -> (usize, usize) {
    let i = i.min(b.len());
    let s = b[..i]
        .iter()
        .rposition(|&c| !is_word(c))
        .map_or(0, |p| p + 1);
    let e = b[i..]
        .iter()
        .position(|&c| !is_word(c))
        .map_or(b.len(), |p| i + p);
    (s, e)
}

/// Replaces the number token at or after a random place by one of [`EXTREME_NUMBERS`].
fn replace_number(rng: &mut Rng, b: &mut Vec<u8>) {
    if b.is_empty() {
        return;
    }
    let from = rng.below(b.len());
    let Some(d) = b[from..].iter().position(u8::is_ascii_digit) else {
        return;
    };
    let (s, e) = word_at(b, from + d);
    b.splice(s..e, rng.pick(EXTREME_NUMBERS).bytes());
}

/// An error message must be one readable line, without Rust debug output (`Err(…)`, `Some(…)`,
/// an `io::ErrorKind` name, a `Vec<…>` type). Quoted input may hold anything else.
pub fn check_message(msg: &str) -> Result<(), String> {
    if msg.is_empty() {
        return Err("empty error message".into());
    }
    if msg.contains('\n') {
        return Err(format!("multi-line error: {msg}"));
    }
    for bad in ["Err(", "Some(", "Ok(", "NotFound", "InvalidData", "Vec<"] {
        if msg.contains(bad) {
            return Err(format!("Rust debug name {bad:?} in: {msg}"));
        }
    }
    Ok(())
}

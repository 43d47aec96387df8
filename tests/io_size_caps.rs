//! Regression (issue 16): the file readers read `/dev/zero` until memory ran out. Every reader
//! now refuses a stream past its cap with an error naming the limit, and a directory at once.

use std::path::Path;

use lgekf_core::model::{Model, SensorLayout, UrdfOptions};
use lgekf_io::{read_amc, read_asf, read_asf_str, read_biomod, read_mot, read_trc};

/// The smallest ASF skeleton the AMC reader needs (a root and nothing else).
const ASF: &str = ":version 1.10\n:name t\n:units\n  mass 1.0\n  length 1.0\n  angle deg\n:root\n  order TX TY TZ RX RY RZ\n  axis XYZ\n  position 0 0 0\n  orientation 0 0 0\n:bonedata\n:hierarchy\nbegin\nend\n";

/// A reader under test: its name and a call that reads a path.
type Reader = (&'static str, Box<dyn Fn(&Path) -> Result<(), String>>);

fn readers() -> Vec<Reader> {
    vec![
        (
            "trc",
            Box::new(|p| read_trc(p).map(|_| ()).map_err(|e| e.to_string())),
        ),
        (
            "mot",
            Box::new(|p| read_mot(p).map(|_| ()).map_err(|e| e.to_string())),
        ),
        (
            "asf",
            Box::new(|p| read_asf(p).map(|_| ()).map_err(|e| e.to_string())),
        ),
        (
            "amc",
            Box::new(|p| {
                let asf = read_asf_str(ASF).expect("a minimal ASF");
                read_amc(p, &asf).map(|_| ()).map_err(|e| e.to_string())
            }),
        ),
        (
            "biomod",
            Box::new(|p| read_biomod(p).map(|_| ()).map_err(|e| e.to_string())),
        ),
        (
            "urdf",
            Box::new(|p| {
                Model::from_urdf_file(p, &UrdfOptions::default())
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        (
            "layout",
            Box::new(|p| {
                SensorLayout::from_json_file(p)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
    ]
}

#[test]
fn readers_refuse_an_endless_stream_with_the_limit_named() {
    let zero = Path::new("/dev/zero");
    if !zero.exists() {
        eprintln!("skipped: /dev/zero is missing on this system");
        return;
    }
    for (name, read) in readers() {
        let t = std::time::Instant::now();
        let e = read(zero).expect_err(name);
        println!("{name}: {e} ({:.2} s)", t.elapsed().as_secs_f64());
        assert!(e.contains("limit"), "{name}: {e}");
    }
}

#[test]
fn readers_refuse_a_directory() {
    let dir = std::env::temp_dir();
    for (name, read) in readers() {
        let e = read(&dir).expect_err(name);
        assert!(e.contains("directory"), "{name}: {e}");
    }
}

//! UIUC propeller database static files: a header `RPM CT CP` and one row per speed.
//! Thrust and torque follow from the coefficients with the diameter (which the file does
//! not hold: from the options, else from a `DxP` size in the file name) and the density.

use std::f64::consts::PI;
use std::path::Path;

use super::{ImportError, ImportOptions, io_err, parse_prop_size};
use crate::dataset::{Dataset, Format, Metadata, Point};
use crate::units::{RHO_STD, rpm_to_rad_s};

/// Reads a UIUC static file.
pub fn load(path: &Path, opts: &ImportOptions) -> Result<Dataset, ImportError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    parse(&text, path, opts)
}

/// Parses UIUC static `text` (named `path` in errors).
pub fn parse(text: &str, path: &Path, opts: &ImportOptions) -> Result<Dataset, ImportError> {
    let file = path.to_owned();
    let stem = path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let size = parse_prop_size(&stem);
    let d = opts
        .diameter_m
        .or(size.map(|s| s.0))
        .ok_or_else(|| ImportError::Structure {
            file: file.clone(),
            line: 0,
            message: "a UIUC static file holds coefficients only: give the propeller diameter"
                .to_owned(),
        })?;
    let (rho, rho_note) = match opts.rho_kg_m3 {
        Some(r) => (r, None),
        None => (
            RHO_STD,
            Some(format!(
                "air density not given: {RHO_STD} kg/m³ (ISA sea level) used"
            )),
        ),
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(ImportError::Structure {
            file,
            line: 1,
            message: "empty file".to_owned(),
        });
    };
    let cols: Vec<String> = header
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|w| !w.is_empty())
        .map(str::to_ascii_uppercase)
        .collect();
    let find = |n: &str| {
        cols.iter()
            .position(|c| c == n)
            .ok_or_else(|| ImportError::MissingColumn {
                file: file.clone(),
                expected: n.to_owned(),
                found: cols.join(", "),
            })
    };
    let (ir, it, ip) = (find("RPM")?, find("CT")?, find("CP")?);
    let mut points = Vec::new();
    for (i, line) in lines {
        let f: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|w| !w.is_empty())
            .collect();
        let get = |k: usize| {
            f.get(k)
                .and_then(|s| s.parse::<f64>().ok())
                .ok_or_else(|| ImportError::Cell {
                    file: file.clone(),
                    line: i + 1,
                    column: k + 1,
                    header: cols[k].clone(),
                    expected: "a number".to_owned(),
                    found: f.get(k).unwrap_or(&"").to_string(),
                })
        };
        let (rpm, ct, cp) = (get(ir)?, get(it)?, get(ip)?);
        let n = rpm / 60.0;
        points.push(Point {
            speed_rad_s: rpm_to_rad_s(rpm),
            thrust_n: Some(ct * rho * n * n * d.powi(4)),
            torque_nm: Some(cp / (2.0 * PI) * rho * n * n * d.powi(5)),
            step: points.len(),
            ..Default::default()
        });
    }
    let mut meta = Metadata {
        propeller: Some(stem.clone()),
        diameter_m: Some(d),
        pitch_m: size.map(|s| s.1),
        air_density_kg_m3: Some(rho),
        source: path.display().to_string(),
        format: Format::UiucStatic,
        ..Default::default()
    };
    meta.notes.extend(rho_note);
    Ok(Dataset {
        meta,
        points,
        steps: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_become_thrust_and_torque_with_the_diameter_from_the_name() {
        let text = "  RPM       CT       CP\n 2000   0.1100   0.0450\n 4000   0.1200   0.0500\n";
        let ds = parse(
            text,
            Path::new("apcsf_10x4.7_static_kt.txt"),
            &ImportOptions::default(),
        )
        .expect("parse");
        assert_eq!(ds.points.len(), 2);
        let d: f64 = 0.254;
        let n = 4000.0 / 60.0;
        let f = 0.12 * RHO_STD * n * n * d.powi(4);
        assert!((ds.points[1].thrust_n.expect("thrust") - f).abs() < 1e-12);
        let q = 0.05 / (2.0 * PI) * RHO_STD * n * n * d.powi(5);
        assert!((ds.points[1].torque_nm.expect("torque") - q).abs() < 1e-12);
        assert!(ds.meta.notes.iter().any(|n| n.contains("ISA")));
        // Without a size anywhere the diameter must be given.
        assert!(parse(text, Path::new("static.txt"), &ImportOptions::default()).is_err());
        let bad = "RPM CT CP\n2000 0.11 x\n";
        let e = parse(
            bad,
            Path::new("apcsf_10x4.7.txt"),
            &ImportOptions::default(),
        )
        .expect_err("bad cell");
        assert!(e.to_string().contains(":2: column 3"), "{e}");
    }

    #[test]
    fn detected_from_content() {
        let text = "RPM CT CP\n2000 0.11 0.045\n";
        assert_eq!(
            crate::import::detect_text(text, Path::new("x.txt")),
            Format::UiucStatic
        );
    }
}

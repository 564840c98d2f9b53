//! APC Propellers' PER3 performance files. Each `PROP RPM = N` block tabulates V (mph),
//! J, efficiency, Ct, Cp, power (hp), torque (in·lbf) and thrust (lbf); the J = 0 row is
//! the static case, the only one a static fit uses. These are APC's predictions.

use std::path::Path;

use super::{ImportError, io_err, parse_prop_size};
use crate::dataset::{Dataset, Format, Metadata, Point};
use crate::units::{N_PER_LBF, NM_PER_INLBF, rpm_to_rad_s};

/// Reads the static rows of a PER3 file.
pub fn load(path: &Path) -> Result<Dataset, ImportError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    parse(&text, path)
}

/// Parses PER3 `text` (named `path` in errors).
pub fn parse(text: &str, path: &Path) -> Result<Dataset, ImportError> {
    let file = path.to_owned();
    let name = text.split_whitespace().next().unwrap_or("").to_owned();
    let mut points = Vec::new();
    let mut rpm: Option<(f64, usize)> = None;
    let mut rho_implied = Vec::new();
    let size = parse_prop_size(&name);
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let t = line.trim();
        if let Some(rest) = t.strip_prefix("PROP RPM =") {
            let v = rest.trim().parse::<f64>().map_err(|_| ImportError::Cell {
                file: file.clone(),
                line: line_no,
                column: line.find('=').map_or(1, |c| c + 2),
                header: "PROP RPM".to_owned(),
                expected: "a speed in r/min".to_owned(),
                found: rest.trim().to_owned(),
            })?;
            rpm = Some((v, line_no));
            continue;
        }
        let Some((n_rpm, _)) = rpm else { continue };
        let fields: Vec<&str> = t.split_whitespace().collect();
        if fields.len() < 8 || fields[0].parse::<f64>().is_err() {
            continue;
        }
        let num = |k: usize, header: &str| {
            fields[k].parse::<f64>().map_err(|_| ImportError::Cell {
                file: file.clone(),
                line: line_no,
                column: k + 1,
                header: header.to_owned(),
                expected: "a number".to_owned(),
                found: fields[k].to_owned(),
            })
        };
        let j = num(1, "J (Adv Ratio)")?;
        if j != 0.0 {
            continue;
        }
        let ct = num(3, "Ct")?;
        let torque = num(6, "Torque (In-Lbf)")? * NM_PER_INLBF;
        let thrust = num(7, "Thrust (Lbf)")? * N_PER_LBF;
        let w = rpm_to_rad_s(n_rpm);
        if let Some((d, _)) = size {
            let n = n_rpm / 60.0;
            if ct > 0.0 {
                rho_implied.push(thrust / (ct * n * n * d.powi(4)));
            }
        }
        points.push(Point {
            speed_rad_s: w,
            thrust_n: Some(thrust),
            torque_nm: Some(torque),
            step: points.len(),
            ..Default::default()
        });
        // One static row per block.
        rpm = None;
    }
    if points.is_empty() {
        return Err(ImportError::Structure {
            file,
            line: 0,
            message: "no static (J = 0) rows found under `PROP RPM =` blocks".to_owned(),
        });
    }
    let mut meta = Metadata {
        propeller: Some(name.clone()),
        source: path.display().to_string(),
        format: Format::ApcPer3,
        predicted: true,
        ..Default::default()
    };
    if let Some((d, p)) = size {
        meta.diameter_m = Some(d);
        meta.pitch_m = Some(p);
    }
    // The density APC used, recovered from Ct and the thrust of the rows with enough
    // digits (the fastest third), so that C_T comes out in APC's own convention.
    if !rho_implied.is_empty() {
        let top = &rho_implied[rho_implied.len() * 2 / 3..];
        let rho = top.iter().sum::<f64>() / top.len() as f64;
        meta.air_density_kg_m3 = Some(rho);
        meta.notes.push(format!(
            "air density {rho:.4} kg/m³ implied by APC's Ct and thrust columns"
        ));
    }
    meta.notes.push(
        "APC PER3 data are predictions (APC's own blade-element model), not measurements"
            .to_owned(),
    );
    Ok(Dataset {
        meta,
        points,
        steps: Vec::new(),
    })
}

//! Dynamometer grids: three matrices of equal shape per bus voltage, `avg_rpm{V}.csv`
//! (speed, r/min), `avg_trqNm{V}.csv` (torque, N·m) and `curr_setpoints{V}.csv` (motor
//! current set-point, A); rows are speed set-points, columns current set-points.
//! Give the directory (all voltages) or any one of the three files (that voltage).

use std::path::{Path, PathBuf};

use super::{ImportError, io_err};
use crate::dataset::{Dataset, Format, Metadata, Point};
use crate::units::rpm_to_rad_s;

const PREFIXES: [&str; 3] = ["avg_rpm", "avg_trqNm", "curr_setpoints"];

/// True when `path` is named like one of the grid files.
pub fn is_grid_file(path: &Path) -> bool {
    path.file_name()
        .and_then(|f| f.to_str())
        .is_some_and(|f| f.ends_with(".csv") && PREFIXES.iter().any(|p| f.starts_with(p)))
}

fn voltage_tag(path: &Path) -> Option<String> {
    let f = path.file_stem()?.to_str()?;
    PREFIXES
        .iter()
        .find_map(|p| f.strip_prefix(p))
        .map(str::to_owned)
}

fn read_matrix(path: &Path) -> Result<Vec<Vec<f64>>, ImportError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let row = line
            .split(',')
            .enumerate()
            .map(|(j, c)| {
                c.trim().parse::<f64>().map_err(|_| ImportError::Cell {
                    file: path.to_owned(),
                    line: i + 1,
                    column: j + 1,
                    header: format!("grid column {}", j + 1),
                    expected: "a number".to_owned(),
                    found: c.trim().to_owned(),
                })
            })
            .collect::<Result<Vec<f64>, _>>()?;
        out.push(row);
    }
    Ok(out)
}

/// Reads a grid directory or one grid file.
pub fn load(path: &Path) -> Result<Dataset, ImportError> {
    let (dir, tags): (PathBuf, Vec<String>) = if path.is_dir() {
        let mut tags: Vec<String> = std::fs::read_dir(path)
            .map_err(io_err(path))?
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| {
                p.file_name()
                    .and_then(|f| f.to_str())
                    .is_some_and(|f| f.starts_with("avg_trqNm"))
            })
            .filter_map(|p| voltage_tag(&p))
            .collect();
        tags.sort();
        (path.to_owned(), tags)
    } else {
        let tag = voltage_tag(path).unwrap_or_default();
        (
            path.parent().unwrap_or(Path::new(".")).to_owned(),
            vec![tag],
        )
    };
    if tags.is_empty() {
        return Err(ImportError::UnknownFormat {
            file: path.to_owned(),
            reason: "no `avg_trqNm*.csv` grid in the directory".to_owned(),
        });
    }
    let mut points = Vec::new();
    for (repeat, tag) in tags.iter().enumerate() {
        let f = |p: &str| dir.join(format!("{p}{tag}.csv"));
        let (rpm, trq, cur) = (
            read_matrix(&f("avg_rpm"))?,
            read_matrix(&f("avg_trqNm"))?,
            read_matrix(&f("curr_setpoints"))?,
        );
        let volts = tag.parse::<f64>().ok();
        for (r, row) in trq.iter().enumerate() {
            for (c, q) in row.iter().enumerate() {
                let (Some(n), Some(i)) = (
                    rpm.get(r).and_then(|x| x.get(c)),
                    cur.get(r).and_then(|x| x.get(c)),
                ) else {
                    return Err(ImportError::Structure {
                        file: f("avg_trqNm"),
                        line: r + 1,
                        message: format!(
                            "column {} has no matching speed or current cell in the other grid files (all three must have the same shape)",
                            c + 1
                        ),
                    });
                };
                points.push(Point {
                    speed_rad_s: rpm_to_rad_s(*n),
                    torque_nm: Some(*q),
                    motor_current_a: Some(*i),
                    battery_voltage_v: volts,
                    step: r,
                    repeat,
                    ..Default::default()
                });
            }
        }
    }
    Ok(Dataset {
        meta: Metadata {
            source: path.display().to_string(),
            format: Format::DynoGrid,
            notes: vec![format!(
                "dynamometer grid, bus voltage set(s): {}",
                tags.join(", ")
            )],
            ..Default::default()
        },
        points,
        steps: Vec::new(),
    })
}

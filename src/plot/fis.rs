//! `omnifuzz fis plot`: membership functions of every variable and the output surface.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use omnifuzz_controller::fuzzy::{Fis, Variable};

use super::{Labels, PALETTE, Series, heatmap, line_chart};

fn file_safe(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

fn membership_plot(v: &Variable, role: &str, path: &Path) -> anyhow::Result<()> {
    let n = 600;
    let series: Vec<Series> = v
        .terms
        .iter()
        .enumerate()
        .map(|(k, t)| Series {
            name: &t.name,
            points: (0..=n)
                .map(|i| {
                    let x = v.range.0 + (v.range.1 - v.range.0) * i as f64 / n as f64;
                    (x, t.mf.eval(x))
                })
                .collect(),
            color: PALETTE[k % PALETTE.len()],
            dots: false,
        })
        .collect();
    let title = format!("{role} {}: membership functions", v.name);
    line_chart(
        path,
        &Labels { title: &title, x: &v.name, y: "membership" },
        &series,
        Some(v.range),
        Some((-0.02, 1.1)),
        false,
    )
}

/// Writes `<var>.png` for every variable and `surface-*.png` for every output into `out`;
/// returns the paths written.
pub fn plot_all(
    fis: &Fis,
    out: &Path,
    axes: (usize, usize),
    at: Option<&[f64]>,
    resolution: usize,
) -> anyhow::Result<Vec<PathBuf>> {
    // Every argument checked before the first file is written.
    let ni = fis.num_inputs();
    if let Some(a) = at.filter(|a| a.len() != ni) {
        bail!("--at needs {ni} values (one per input), got {}", a.len());
    }
    let (a, b) = axes;
    if ni > 1 && (a == 0 || b == 0 || a > ni || b > ni || a == b) {
        bail!("--inputs must name two different inputs between 1 and {ni}, got {a},{b}");
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut written = Vec::new();
    for (role, vars) in [("input", &fis.inputs[..]), ("output", &fis.outputs[..])] {
        for v in vars {
            let p = out.join(format!("{}-{}.png", role, file_safe(&v.name)));
            membership_plot(v, role, &p)?;
            written.push(p);
        }
    }
    let mut base: Vec<f64> = match at {
        Some(a) => a.to_vec(),
        None => fis.inputs.iter().map(|v| v.midpoint()).collect(),
    };
    let mut y = vec![0.0; fis.num_outputs()];
    for (o, ov) in fis.outputs.iter().enumerate() {
        if ni == 1 {
            let iv = &fis.inputs[0];
            let n = resolution.max(2) * 4;
            let mut pts = Vec::with_capacity(n + 1);
            for i in 0..=n {
                let x = iv.range.0 + (iv.range.1 - iv.range.0) * i as f64 / n as f64;
                fis.evaluate(&[x], &mut y)?;
                pts.push((x, y[o]));
            }
            let p = out.join(format!("surface-{}.png", file_safe(&ov.name)));
            let title = format!("{}: {} over {}", fis.name, ov.name, iv.name);
            let s = [Series { name: &ov.name, points: pts, color: PALETTE[0], dots: false }];
            line_chart(
                &p,
                &Labels { title: &title, x: &iv.name, y: &ov.name },
                &s,
                Some(iv.range),
                None,
                false,
            )?;
            written.push(p);
        } else {
            let (ia, ib) = (a - 1, b - 1);
            let (va, vb) = (&fis.inputs[ia], &fis.inputs[ib]);
            let held: Vec<String> = fis
                .inputs
                .iter()
                .enumerate()
                .filter(|(k, _)| *k != ia && *k != ib)
                .map(|(k, v)| format!("{}={:.3}", v.name, base[k]))
                .collect();
            let title = if held.is_empty() {
                format!("{}: {}", fis.name, ov.name)
            } else {
                format!("{}: {} ({})", fis.name, ov.name, held.join(", "))
            };
            let p = out.join(format!(
                "surface-{}-{}-{}.png",
                file_safe(&ov.name),
                file_safe(&va.name),
                file_safe(&vb.name)
            ));
            heatmap(
                &p,
                &Labels { title: &title, x: &va.name, y: &vb.name },
                va.range,
                vb.range,
                resolution,
                &ov.name,
                |x, yv| {
                    base[ia] = x;
                    base[ib] = yv;
                    fis.evaluate(&base, &mut y)?;
                    Ok(y[o])
                },
            )?;
            written.push(p);
        }
    }
    Ok(written)
}

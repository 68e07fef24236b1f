//! `hil compare`: several models (node parameters files) on one scenario,
//! one table laid out like the paper's Table 1 (interventions, W_eff and
//! W_cmd from the on-car protocol; crashes and W_cmd from the VISTA
//! protocol when the scenario is scored by both).

use crate::sim::score::Metrics;

/// One row of the table.
#[derive(Clone, Debug)]
pub struct Row {
    pub model: String,
    pub driver: Option<Metrics>,
    pub vista: Option<Metrics>,
}

fn num(v: Option<f64>, d: usize) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.d$}"))
}

/// The table as text (Markdown).
pub fn table(rows: &[Row]) -> String {
    let mut s = String::new();
    s.push_str(
        "| model | interventions | km / intervention | W_eff deg/s | W_cmd deg/s | VISTA crashes | VISTA W_cmd | lateral MAE m | swerve rate % |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let d = r.driver.as_ref();
        let v = r.vista.as_ref();
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.model,
            d.map_or_else(|| "-".into(), |m| m.interventions.to_string()),
            num(d.and_then(|m| m.km_per_intervention), 3),
            num(d.and_then(|m| m.w_eff_deg_s), 2),
            num(d.and_then(|m| m.w_cmd_deg_s), 2),
            v.map_or_else(|| "-".into(), |m| m.crashes.to_string()),
            num(v.and_then(|m| m.w_cmd_deg_s), 2),
            num(d.or(v).and_then(|m| m.lateral.mae_m), 3),
            num(d.or(v).and_then(|m| m.swerve_rate).map(|x| x * 100.0), 1),
        ));
    }
    s
}

/// Runs every parameters file on the scenario (in process), each into
/// `out/<params stem>/` (and `.../vista/` with `vista`).
pub fn run_compare(
    scenario: &std::path::Path,
    params: &[std::path::PathBuf],
    vista: bool,
    out: &std::path::Path,
    quiet: bool,
) -> anyhow::Result<Vec<Row>> {
    use super::run::run_prepared;
    use super::setup::prepare;
    use crate::sim::Protocol;
    let mut rows = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for p in params {
        let mut stem = p
            .file_stem()
            .map_or_else(|| "model".to_string(), |s| s.to_string_lossy().into_owned());
        while !seen.insert(stem.clone()) {
            stem.push('_');
        }
        let mut row = Row {
            model: stem.clone(),
            driver: None,
            vista: None,
        };
        let protocols: Vec<Protocol> = if vista {
            vec![Protocol::Driver, Protocol::Vista]
        } else {
            vec![Protocol::Driver]
        };
        for proto in protocols {
            let dir = match proto {
                Protocol::Driver => out.join(&stem),
                Protocol::Vista => out.join(&stem).join("vista"),
            };
            let mut prep = prepare(scenario, Some(p), &dir)?;
            prep.scenario.protocol = proto;
            prep.world.protocol = proto;
            if !quiet {
                eprintln!("hil compare: {stem} ({proto:?}) -> {}", dir.display());
            }
            let done = run_prepared(prep, &dir, &mut |_| {})?;
            match proto {
                Protocol::Driver => row.driver = Some(done.scores.total),
                Protocol::Vista => row.vista = Some(done.scores.total),
            }
        }
        rows.push(row);
    }
    let t = table(&rows);
    std::fs::write(out.join("compare.md"), &t)?;
    Ok(rows)
}

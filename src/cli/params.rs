//! `e2e-steer params`: print the defaults, or check a parameters file and
//! print what it resolves to (every key, defaults filled in).

use anyhow::Context;
use clap::Subcommand;
use e2e_steer::config::Params;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum ParamsCommand {
    /// Print a complete parameters file with every default.
    Defaults,
    /// Validate a parameters file and print the effective parameters.
    Check { file: PathBuf },
}

fn print(params: &Params) -> anyhow::Result<()> {
    #[derive(serde::Serialize)]
    struct Section<'a> {
        #[serde(rename = "ros__parameters")]
        p: &'a Params,
    }
    let mut doc = BTreeMap::new();
    doc.insert("e2e_steer", Section { p: params });
    print!("{}", serde_yaml_ng::to_string(&doc)?);
    Ok(())
}

pub fn run(cmd: ParamsCommand) -> anyhow::Result<()> {
    match cmd {
        ParamsCommand::Defaults => print(&Params::default()),
        ParamsCommand::Check { file } => {
            let p =
                Params::from_file(&file).with_context(|| format!("checking {}", file.display()))?;
            print(&p)
        }
    }
}

//! `ogr review list | show ID | accept ID | reject ID --why …`.

use super::Context;
use clap::Subcommand;
use ogr_sandbox::{ReviewRequest, ReviewStore};
use std::process::ExitCode;

/// Review subcommands.
#[derive(Subcommand)]
pub enum ReviewCommand {
    /// List every request (pending first).
    List,
    /// Show one request in full.
    Show {
        /// The request id.
        id: String,
    },
    /// Accept a request once the registry defines its variable.
    Accept {
        /// The request id.
        id: String,
        /// A comment for the record.
        #[arg(long)]
        comment: Option<String>,
    },
    /// Reject a request, saying why.
    Reject {
        /// The request id.
        id: String,
        /// The reason, recorded in the request.
        #[arg(long)]
        why: String,
    },
}

/// Runs a review subcommand.
pub fn run(ctx: &Context, cmd: ReviewCommand) -> anyhow::Result<ExitCode> {
    let store = ReviewStore::new(&ctx.reviews);
    match cmd {
        ReviewCommand::List => {
            let (mut requests, problems) = store.list()?;
            requests.sort_by_key(|r| r.status != ogr_sandbox::ReviewStatus::Pending);
            if requests.is_empty() {
                println!("no review requests in {}", store.dir().display());
            } else {
                let mut rows = vec![vec![
                    "id".to_string(),
                    "status".into(),
                    "variable".into(),
                    "requested by".into(),
                ]];
                rows.extend(requests.iter().map(|r| {
                    vec![
                        r.id.clone(),
                        r.status.to_string(),
                        r.variable.clone(),
                        format!("{} ({})", r.script_path, r.origin),
                    ]
                }));
                print!("{}", super::columns(&rows));
            }
            for p in &problems {
                eprintln!("warning: {p}");
            }
            Ok(ExitCode::SUCCESS)
        }
        ReviewCommand::Show { id } => {
            print!("{}", describe(&store.get(&id)?));
            Ok(ExitCode::SUCCESS)
        }
        ReviewCommand::Accept { id, comment } => {
            let registry = ctx.load_registry()?;
            let accepted = store.accept(&id, &registry, comment.as_deref())?;
            println!(
                "accepted {}: `{}` is now in {}",
                id,
                accepted.request.variable,
                registry.file()
            );
            println!("scripts that can now be rechecked (ogr reward check SCRIPT):");
            for s in &accepted.recheck {
                println!("  {s}");
            }
            Ok(ExitCode::SUCCESS)
        }
        ReviewCommand::Reject { id, why } => {
            let r = store.reject(&id, &why)?;
            println!("rejected {}: {}", r.id, why);
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// A request as readable text.
pub fn describe(r: &ReviewRequest) -> String {
    let or_dash = |o: &Option<String>| o.clone().unwrap_or_else(|| "-".into());
    format!(
        "id:        {}\nvariable:  {}\nstatus:    {}\nproposed:  type {}, unit {}, meaning {}\nscript:    {} (sha256 {})\norigin:    {}\ncreated:   {}\nupdated:   {}\ncomment:   {}\n",
        r.id,
        r.variable,
        r.status,
        or_dash(&r.proposed.ty),
        or_dash(&r.proposed.unit),
        or_dash(&r.proposed.meaning),
        r.script_path,
        &r.script_hash[..r.script_hash.len().min(16)],
        r.origin,
        r.created,
        r.updated,
        or_dash(&r.reviewer_comment),
    )
}

//! `game stress`: the numerical stress report of `engine::lab::stress`.

use engine::lab::stress::{StressOptions, markdown, run as run_stress, worst};

use crate::cli::StressArgs;
use crate::output::{AppError, check_writable, write_atomic};

/// Runs the report, prints it, optionally writes and checks it.
pub fn run(args: &StressArgs) -> Result<(), AppError> {
    if let Some(out) = &args.out {
        check_writable(out)?;
    }
    let rows = run_stress(&StressOptions {
        times: args.times.clone(),
        samples: args.samples,
        ..StressOptions::default()
    });
    let table = markdown(&rows);
    print!("{table}");
    let (length, angle) = worst(&rows);
    println!("\nworst engine deviation: {length:.2e} world units, {angle:.2e} rad");
    if let Some(out) = &args.out {
        write_atomic(out, table.as_bytes())?;
        eprintln!("wrote {}", out.display());
    }
    if args.check && (length > 1e-5 || angle > 1e-5) {
        return Err(AppError::CheckFailed(format!(
            "deviation over 1e-5: {length:.2e} world units, {angle:.2e} rad"
        )));
    }
    Ok(())
}

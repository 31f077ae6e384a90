//! `game scene`: print the default scene as RON, or check scene files.

use engine::core::scene::default_scene_file;
use engine::core::scene_file::SceneFile;

use crate::cli::SceneArgs;
use crate::output::AppError;

/// Prints or checks.
pub fn run(args: &SceneArgs) -> Result<(), AppError> {
    if args.print_default || args.check.is_empty() {
        println!("{}", default_scene_file().to_ron());
        return Ok(());
    }
    let mut failed = 0;
    for path in &args.check {
        match SceneFile::load(path) {
            Ok(scene) => println!(
                "{}: ok ({} spheres, {} planes, {} lights)",
                path.display(),
                scene.spheres.0.len(),
                scene.planes.0.len(),
                scene.lights.0.len()
            ),
            Err(e) => {
                eprintln!("error: {e}");
                failed += 1;
            }
        }
    }
    if failed > 0 {
        return Err(AppError::Usage(format!(
            "{failed} of {} scene files are invalid",
            args.check.len()
        )));
    }
    Ok(())
}

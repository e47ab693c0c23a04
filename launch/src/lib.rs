//! The launcher as a library: launch files and the plan made from them, the supervisor of a
//! run's processes, the trial monitor, the run directory and the results a run leaves.
//! The `rivals` binary is a thin command line over [`session`]; the paper's experiments
//! (`rivals-experiments`) build launch files with [`launch_file::LaunchFile`] and read runs
//! back through [`run_dir`] and [`results`].

pub mod affinity;
pub mod console;
pub mod expand;
pub mod launch_file;
pub mod monitor;
pub mod plot;
pub mod results;
pub mod run_dir;
pub mod session;
pub mod supervisor;
pub mod swap;

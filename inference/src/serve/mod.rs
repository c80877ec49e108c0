//! The serving process, `bdg-inference`: object clouds in, ranked grasp sets out.
//!
//! It subscribes `ObjectCloud` and `ExecutorStatus`. When the executor is Idle (its status
//! fresh) and a cloud newer than the last one served arrives, it answers with ONE `GraspSet`,
//! built in place in shared memory: the candidates ranked best first ([`crate::rank`]),
//! `cloud_seq` = the cloud's header seq, header source `INFERENCE`. Then it waits for the
//! executor's answer to that set (it took a goal, or counted a rejection) before serving again,
//! so a second set never reaches an executor that is already planning the first.
//!
//! `[inference] synthesis = "analytic"` (`--synthesis analytic`) swaps only the synthesis for
//! the "without DDPM" baseline: one candidate per cloud, the analytic grasp of the cloud's
//! geometry (palms symmetric about its centre) with both hands fully open, ranked and served
//! by the same rules; no checkpoint is loaded.
//!
//! What cannot give a grasp gives a set flagged invalid, with a [`GraspSetReason`], never an
//! unclipped or non-finite pose: a model that failed to load, a cloud perception flagged, a
//! cloud too small or with a non-finite point, non-finite samples, a cloud that gives no
//! analytic grasp, a ranking that rejected every candidate. The executor refuses such a set
//! and stays Idle.
//!
//! - [`config`]: the `[inference]` table (synthesis, sampler, candidates, seed, ranking,
//!   gating).
//! - [`gate`]: when a cloud is a request to answer (pure; no I/O).
//! - [`synthesis`]: one cloud → one answer → one `GraspSet` (pure but for the model).
//! - [`analytic`]: the baseline's candidate from the cloud alone.
//! - [`process`]: the loop over the ports.
//! - [`model_path`]: where the shipped checkpoint is.
//!
//! [`GraspSetReason`]: shm_schema::GraspSetReason

pub mod analytic;
pub mod config;
pub mod gate;
pub mod model_path;
pub mod process;
pub mod synthesis;

pub use config::{ServeConfig, Synthesis};
pub use gate::{Gate, Waiting};
pub use model_path::shipped_model_path;
pub use process::{run, ServeStats};
pub use synthesis::{Answer, Offered, Synthesiser};

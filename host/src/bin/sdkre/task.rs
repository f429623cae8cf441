//! `sdkre task list|show`: the tasks, their observation views, layouts and LLM context.

use clap::Subcommand;
use serde_json::json;

use super::common::{Outcome, print_json, spec_of};

#[derive(Subcommand)]
pub enum TaskCmd {
    /// The tasks, one per line.
    List {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// One task: its description, actions, and the `Obs` view reward code sees.
    Show {
        /// Task name, or the path of a task file (`.toml`).
        #[arg(
            value_name = "TASK",
            required_unless_present = "task_flag",
            conflicts_with = "task_flag"
        )]
        task: Option<String>,
        /// The same, given as every other command takes it (`--task robot.toml`).
        #[arg(long = "task", value_name = "TASK")]
        task_flag: Option<String>,
        /// Only the `Obs` view (Rust).
        #[arg(long)]
        view: bool,
        /// Only the flat row layout (offsets, widths) for other component toolchains.
        #[arg(long)]
        layout: bool,
        /// Only the text given to a language model as environment code.
        #[arg(long)]
        context: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Runs `sdkre task`.
pub fn run(t: TaskCmd) -> Outcome {
    match t {
        TaskCmd::List { json } => {
            let tasks = sdkre_tasks::built_ins();
            if json {
                let list: Vec<_> = tasks
                    .iter()
                    .map(|d| {
                        let s = &d.spec;
                        json!({"name": s.name, "description": s.description, "obs_width": s.obs_width(), "act_dim": s.act_dim, "row_width": s.row_width(), "source": d.source})
                    })
                    .collect();
                print_json(&json!(list));
            } else {
                for d in &tasks {
                    let s = &d.spec;
                    println!(
                        "{:<14} obs {:>3}  act {:>2}  {}",
                        s.name,
                        s.obs_width(),
                        s.act_dim,
                        s.description
                    );
                }
                println!(
                    "\n(or --task path/to/task.toml: a robot of your own, see tasks/models/ant.toml, or a Gymnasium environment, see examples/gymnasium/inverted-pendulum.toml)"
                );
            }
            Ok(())
        }
        TaskCmd::Show {
            task,
            task_flag,
            view,
            layout,
            context,
            json,
        } => {
            let task = task.or(task_flag).expect("clap requires a task");
            let s = spec_of(&task)?;
            if json {
                let l = s.layout();
                let fields: Vec<_> = l
                    .fields
                    .iter()
                    .map(|p| json!({"name": p.field.name, "offset": p.offset, "width": p.field.width, "kind": format!("{:?}", p.field.kind).to_lowercase(), "unit": p.field.unit, "doc": p.field.doc}))
                    .collect();
                print_json(&json!({
                    "name": s.name, "description": s.description, "act_dim": s.act_dim, "act_doc": s.act_doc,
                    "max_episode_steps": s.max_episode_steps, "control_dt": s.control_dt, "tps": s.tps_doc,
                    "layout_hash": l.hash, "row_width": l.row_width, "fields": fields, "obs_view": s.obs_view(),
                }));
            } else if view {
                print!("{}", s.obs_view());
            } else if layout {
                print!("{}", s.layout_text());
            } else if context {
                print!("{}", s.context());
            } else {
                println!("{}: {}", s.name, s.description);
                println!("TPS: {}\n", s.tps_doc);
                print!("{}", s.context());
            }
            Ok(())
        }
    }
}

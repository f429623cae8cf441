//! Articulated-body dynamics of sdkre's own, in joint space: the robot's tree compiled from its
//! MJCF model ([`tree`]), the smooth dynamics ([`smooth`]: kinematics, the composite rigid body
//! algorithm into the tree-sparse mass matrix, its `LᵀDL` factorisation along the tree, and the
//! recursive Newton–Euler bias forces), in double precision over `f64` spatial algebra
//! ([`m3`]). Written from Featherstone's *Rigid Body Dynamics Algorithms* (2008) and MuJoCo's
//! "Computation" chapter; checked against MuJoCo's `mj_forward` (`tests/physics.rs`).

pub mod contact;
pub mod m3;
pub mod physics;
pub mod smooth;
pub mod solver;
pub mod step;
pub mod tree;

pub use physics::Articulated;
pub use smooth::{Chains, Data};
pub use tree::{Tree, TreeError};

use crate::robot::RobotDef;

/// A robot's model compiled for the articulated backend.
#[derive(Clone)]
pub struct Compiled {
    /// The tree.
    pub tree: Tree,
    /// The mass matrix's sparsity.
    pub chains: Chains,
}

impl Compiled {
    /// `def`'s model compiled.
    pub fn of(def: &RobotDef) -> Result<Compiled, TreeError> {
        Compiled::from_parts(
            &def.model,
            &def.layout,
            def.file.self_collisions,
            def.file.floor_friction,
        )
    }

    /// A model laid out by `layout` compiled.
    pub fn from_parts(
        model: &crate::robot::mjcf::Model,
        layout: &crate::robot::layout::Layout,
        self_collisions: bool,
        floor_friction: f32,
    ) -> Result<Compiled, TreeError> {
        let tree = Tree::new(
            model,
            layout,
            &tree::Options {
                self_collisions,
                floor_friction: f64::from(floor_friction),
            },
        )?;
        let chains = Chains::new(&tree);
        Ok(Compiled { tree, chains })
    }

    /// A fresh state at the start.
    pub fn data(&self) -> Data {
        Data::new(&self.tree, &self.chains)
    }

    /// The smooth dynamics at `d`'s state with no applied forces: kinematics, velocities, the
    /// mass matrix and its factor, the bias forces, and the joint accelerations
    /// `M⁻¹·(passive − bias)` (joint damping and stiffness as passive forces).
    pub fn forward(&self, d: &mut Data) -> Vec<f64> {
        let t = &self.tree;
        d.kinematics(t);
        d.velocities(t);
        d.crba(t, &self.chains);
        d.factor(&self.chains, &vec![0.0; t.nv]);
        d.rnea(t, 9.81);
        let mut f: Vec<f64> = d.bias.iter().map(|b| -b).collect();
        for j in &t.joints {
            if j.kind == tree::Kind::Hinge {
                let k = j.dadr;
                f[k] -= j.damping * d.qvel[k] + j.stiffness * d.qpos[j.qadr];
            }
        }
        d.solve(&self.chains, &mut f);
        f
    }
}

#[cfg(test)]
mod tests;

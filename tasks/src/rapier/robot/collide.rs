//! Which geoms collide, as MuJoCo decides it, applied to each pair the broad phase finds:
//!
//! 1. a `<contact><pair>` names the two geoms: they collide, whatever follows;
//! 2. their rigid bodies are a parent and its child (MuJoCo's `filterparent`; welded bodies are
//!    their parent's), or an `<exclude>` names their bodies: they do not;
//! 3. both are parts of the robot and the task has `self_collisions = false`: they do not;
//! 4. otherwise they collide when the `contype` of one meets the `conaffinity` of the other.
//!
//! Every collider carries its entry in the table as `user_data`.

use std::collections::HashSet;

use rapier3d::prelude::*;

/// What the rule needs of one collider.
#[derive(Clone, Copy, Debug)]
pub struct GeomInfo {
    /// MuJoCo's collision bits.
    pub contype: u32,
    /// See `contype`.
    pub conaffinity: u32,
    /// Whether it is part of the robot (not the ground or an object).
    pub robot: bool,
}

/// The collision rule of one built model.
#[derive(Clone, Debug, Default)]
pub struct Filter {
    /// By collider `user_data`.
    pub geoms: Vec<GeomInfo>,
    /// Explicit pairs, by table index (smaller first).
    pub pairs: HashSet<(u32, u32)>,
    /// Rigid-body pairs that never collide, by handle index (smaller first).
    pub excluded: HashSet<(u32, u32)>,
    /// Whether parts of the robot collide with each other by their bits.
    pub self_collisions: bool,
}

fn ordered(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

impl Filter {
    /// Adds a collider's entry; returns its index (the collider's `user_data`).
    pub fn add(&mut self, info: GeomInfo) -> u32 {
        self.geoms.push(info);
        (self.geoms.len() - 1) as u32
    }

    /// Two rigid bodies never collide.
    pub fn exclude(&mut self, a: RigidBodyHandle, b: RigidBodyHandle) {
        self.excluded
            .insert(ordered(a.0.into_raw_parts().0, b.0.into_raw_parts().0));
    }

    /// Whether colliders `a` and `b` (table indices) of rigid bodies `ra` and `rb` collide.
    pub fn collide(
        &self,
        a: u32,
        b: u32,
        ra: Option<RigidBodyHandle>,
        rb: Option<RigidBodyHandle>,
    ) -> bool {
        if self.pairs.contains(&ordered(a, b)) {
            return true;
        }
        if let (Some(x), Some(y)) = (ra, rb)
            && self
                .excluded
                .contains(&ordered(x.0.into_raw_parts().0, y.0.into_raw_parts().0))
        {
            return false;
        }
        let (Some(ga), Some(gb)) = (self.geoms.get(a as usize), self.geoms.get(b as usize)) else {
            return true;
        };
        if ga.robot && gb.robot && !self.self_collisions {
            return false;
        }
        ga.contype & gb.conaffinity != 0 || gb.contype & ga.conaffinity != 0
    }
}

impl PhysicsHooks for Filter {
    fn filter_contact_pair(&self, c: &PairFilterContext) -> Option<SolverFlags> {
        let data = |h: ColliderHandle| c.colliders.get(h).map(|x| x.user_data as u32);
        let (Some(a), Some(b)) = (data(c.collider1), data(c.collider2)) else {
            return Some(SolverFlags::COMPUTE_RIGID_IMPULSES);
        };
        self.collide(a, b, c.rigid_body1, c.rigid_body2)
            .then_some(SolverFlags::COMPUTE_RIGID_IMPULSES)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(contype: u32, conaffinity: u32, robot: bool) -> GeomInfo {
        GeomInfo {
            contype,
            conaffinity,
            robot,
        }
    }

    #[test]
    fn the_rule_is_mujocos() {
        let mut f = Filter {
            self_collisions: true,
            ..Filter::default()
        };
        let hand = f.add(info(1, 0, true));
        let finger = f.add(info(1, 0, true));
        let cube = f.add(info(1, 1, false));
        let visual = f.add(info(0, 0, false));
        let ground = f.add(info(1, 1, false));
        // contype 1 meets conaffinity 1 one way: the hand touches the cube and the ground.
        assert!(f.collide(hand, cube, None, None));
        assert!(f.collide(finger, ground, None, None));
        // Two hand geoms with conaffinity 0 never meet, unless a pair names them.
        assert!(!f.collide(hand, finger, None, None));
        f.pairs.insert(ordered(hand, finger));
        assert!(f.collide(finger, hand, None, None));
        assert!(!f.collide(visual, cube, None, None));
        // Excluded bodies do not touch by their bits.
        let (b1, b2) = (
            RigidBodyHandle::from_raw_parts(3, 0),
            RigidBodyHandle::from_raw_parts(7, 0),
        );
        f.exclude(b2, b1);
        assert!(!f.collide(cube, ground, Some(b1), Some(b2)));
        // Without self-collisions robot parts never touch by their bits.
        let a = f.add(info(1, 1, true));
        let b = f.add(info(1, 1, true));
        assert!(f.collide(a, b, None, None));
        f.self_collisions = false;
        assert!(!f.collide(a, b, None, None));
        assert!(f.collide(a, cube, None, None));
    }
}

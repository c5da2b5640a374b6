//! Typed indices: [`JointId`], [`LimbId`], [`DofId`] and [`ArmId`] name the table
//! they index, so a limb cannot be passed where a joint is expected, nor
//! a DOF of a pose vector where a joint's own DOF number is (rapier's
//! `RigidBodyHandle` is the model). The obstacle's
//! ([`ObstacleId`](crate::core::collision::ObstacleId)) is made the same way.
//!
//! # Why the index is public
//! An id says which table it indexes; it does not prove that it is in
//! range. Only the skeleton (or scene) that made it knows that, and a
//! private field would not change it: anyone may still build an id from
//! a number. So the number is the public field, constructing one from a
//! raw index (`LimbId(3)`) is plain to see at the few places that do (a
//! loop over a table, a wire index), and [`LimbId::index`] reads it back
//! where a plain slice position is needed.
//!
//! # Indexing
//! Any slice or `Vec` can be indexed by an id (`sk.limbs[limb]`,
//! `frames.joint[limb.joint]`, `pose[dof]`): the tables laid out by joint,
//! limb or DOF are many (poses, capsules, frames, speeds) and each reads
//! best indexed by the id it is laid out by. What is typed is the index,
//! not the table: `Vec<Capsule>` does not know it is by limb.

/// Declares a typed index: a `Copy` newtype over its position, ordered as
/// the position, readable with `index()`, and usable as the index of any
/// slice or `Vec` (`Index`/`IndexMut`).
macro_rules! typed_index {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $name(pub usize);

        impl $name {
            /// The position in the table it indexes.
            pub const fn index(self) -> usize {
                self.0
            }
        }

        impl<T> std::ops::Index<$name> for [T] {
            type Output = T;

            fn index(&self, id: $name) -> &T {
                &self[id.0]
            }
        }

        impl<T> std::ops::IndexMut<$name> for [T] {
            fn index_mut(&mut self, id: $name) -> &mut T {
                &mut self[id.0]
            }
        }

        impl<T> std::ops::Index<$name> for Vec<T> {
            type Output = T;

            fn index(&self, id: $name) -> &T {
                &self[id.0]
            }
        }

        impl<T> std::ops::IndexMut<$name> for Vec<T> {
            fn index_mut(&mut self, id: $name) -> &mut T {
                &mut self[id.0]
            }
        }
    };
}

pub(crate) use typed_index;

typed_index!(
    /// A joint of a skeleton: its position in [`Skeleton::joints`](super::Skeleton::joints)
    /// (and in every table laid out by joint, such as a pose's frames).
    JointId
);

typed_index!(
    /// A DOF of a skeleton: its position in a pose vector (and in every
    /// table laid out like one, such as a pose's world axes). Not the DOF's
    /// number among its joint's own (`dof_owner` gives both), nor its place
    /// among an arm's model DOFs: those stay plain numbers, as does the
    /// dimension of a spline, which also interpolates the arm's model DOFs
    /// alone.
    DofId
);

typed_index!(
    /// An arm of a skeleton: its position in [`Skeleton::arms`](super::Skeleton::arms).
    ArmId
);

typed_index!(
    /// A limb of a skeleton: its position in [`Skeleton::limbs`](super::Skeleton::limbs)
    /// (and in every table laid out by limb, such as a pose's capsules).
    LimbId
);

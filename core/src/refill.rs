//! `Clone` whose `clone_from` refills a value in place.
//!
//! A derived `Clone` implements `clone_from` as a fresh clone: every vector
//! is allocated anew and its pages are faulted in on first write. The run
//! loop keeps a copy of the state every thousand steps (the last good one,
//! for a run that has to stop); at N = 64000 that copy is some 13 MB, and
//! taking it afresh cost 7-8 ms. [`refilled_clone`] writes `Clone` with a
//! field-wise `clone_from`, so that vectors keep their buffers.

/// Implement `Clone` for a struct by its fields, `clone_from` field by
/// field. Every field must be listed: a field added to the struct and not
/// here is a compile error (the patterns are exhaustive).
macro_rules! refilled_clone {
    ($ty:ident { $($field:ident),* $(,)? }) => {
        impl Clone for $ty {
            fn clone(&self) -> Self {
                let $ty { $($field),* } = self;
                $ty { $($field: $field.clone()),* }
            }

            fn clone_from(&mut self, source: &Self) {
                let $ty { $($field),* } = self;
                $($field.clone_from(&source.$field);)*
            }
        }
    };
}

pub(crate) use refilled_clone;

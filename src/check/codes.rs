//! The stable codes of the checker's diagnostics. A code never changes
//! meaning; new mistakes get new codes.

macro_rules! codes {
    ($($name:ident => $doc:literal,)*) => {
        $(
            #[doc = $doc]
            pub const $name: &str = concat!("sigmatask::check::", stringify!($name));
        )*
        /// Every code, for documentation and tests.
        pub const ALL: &[&str] = &[$($name),*];
    };
}

#[allow(non_upper_case_globals)]
mod list {
    codes! {
        missing_task => "The file has no `task NAME` header.",
        task_not_first => "`task NAME` is not the first statement.",
        duplicate_task => "Two `task` headers.",
        duplicate_cell => "Two `cell` statements.",
        cell_file => "The cell file named by `cell` cannot be read or is invalid.",
        label_not_on_step => "A label on a statement that is not a step.",
        duplicate_label => "Two steps with one label.",
        duplicate_part => "Two parts with one name.",
        unknown_part => "A part that is not declared.",
        unknown_shape => "A part shape other than `box` or `mesh`.",
        shape_arguments => "A shape with the wrong number or kind of arguments.",
        mesh_unit_missing => "`mesh(…)` without `unit=`: STL has no units.",
        mesh_file => "A mesh file that cannot be read.",
        mesh_file_invalid => "A mesh file that is not binary or ASCII STL.",
        mesh_not_closed => "A mesh with open edges, edges of more than two faces, or no volume.",
        mesh_not_oriented => "A mesh with flipped faces, or inside out.",
        mesh_implausible_size => "A mesh whose size at its unit is not a part's (1 mm to 2 m).",
        hole_not_in_mesh => "A hole declared where the mesh has no bore.",
        hole_differs_from_mesh => "A hole whose radius or depth differs from the mesh's bore.",
        pin_off_surface => "A pin whose base does not sit on a face of its mesh.",
        duplicate_feature => "Two features of one part with one name.",
        unknown_feature => "A feature the part does not have.",
        feature_outside_part => "A feature whose position lies outside its part's box.",
        vector_arity => "A position vector without exactly three components.",
        unknown_camera => "A camera the cell does not have.",
        unknown_option => "An option key the statement does not take.",
        duplicate_option => "An option given twice.",
        missing_option => "A required option is absent.",
        unknown_value => "A word value the option does not take.",
        wrong_unit => "A quantity whose unit has the wrong dimension.",
        missing_unit => "A physical quantity written as a bare number.",
        non_positive => "A size, force, speed or time that is zero or negative.",
        not_a_count => "A count that is not a whole number.",
        count_out_of_range => "A count outside its allowed range.",
        number_out_of_range => "A number too large to represent.",
        percent_out_of_range => "A percentage outside 0–100 %.",
        not_located => "A step needs a belief about a part that was never located.",
        gripper_busy => "A step needs an empty gripper while it holds a part.",
        already_held => "A grasp of the part the gripper already holds.",
        not_held => "A step needs a held part.",
        touch_held => "`touch localize` of a part the gripper holds.",
        locate_held => "`locate` of a part the gripper holds.",
        moves_fixed_part => "A step that would move a `fixed` part.",
        insert_same_part => "An insertion of a part onto itself.",
        hole_onto_hole => "`insert pin` of a hole onto a hole.",
        pin_onto_pin => "`insert pin` of a pin onto a pin.",
        no_clearance => "A hole whose radius is not larger than its pin's.",
        no_matching_features => "`pins=N` without N matching features at matching spacing.",
        rotate_bound_single_pin => "`rotate-bound` with a single pin.",
        too_wide_for_gripper => "A grasp of a part wider than the gripper opens, at every height and on every side.",
        unknown_step => "An expectation names a step that does not exist.",
        ambiguous_step => "An expectation names a verb that several steps share.",
        unknown_function => "A predicate other than `sigma` or `shrink`.",
        unknown_axis => "An axis other than x y z rx ry rz (or `volume` for `shrink`).",
        volume_needs_shrink => "`sigma(volume)`: volume is only measured as a shrink.",
        no_belief_after_step => "An expectation about a part that has no belief after the step.",
        no_belief_before_step => "A `shrink` over a step before which the part had no belief.",
        no_table => "`place … on table` in a cell that states no `[table]`.",
        place_onto_itself => "`place` of a part onto itself.",
        place_on_pin => "`place` onto a part with a pin standing out of its top face.",
        relative_to_itself => "An expectation of a part relative to itself.",
    }
}

pub use list::*;

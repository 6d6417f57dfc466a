"""Test tiers: markers by what a test needs and how long it takes, set here in one place.

- ``cluster``: a real Dask scheduler and workers (``tests/e2e/test_dask.py``);
- ``browser``: headless Chromium (every test that takes the ``browser`` fixture);
- ``linuxcnc``: LinuxCNC's interpreter or the shared harness that runs it;
- ``install``: a fresh interpreter or a wheel built and installed for the test;
- ``slow``: all of the above, and each test that took 0.4 s or more on the project's idle 2-core
  machine (``pytest --durations=0``): whole conversions, property tests with many examples,
  subprocesses.

``python -m pytest -q -m "not slow"`` is the developer tier (under a minute on that machine); the
whole suite (the README's test command, what CI runs) runs every tier.
"""

from __future__ import annotations

import pytest

BY_MODULE = {
    "test_dask.py": "cluster",
    "test_fresh_install.py": "install",
    "test_startup.py": "install",
    "test_linuxcnc.py": "linuxcnc",
    "test_shared_harness.py": "linuxcnc",
}
"""Modules every test of which needs one component."""

SLOW: dict[str, set[str]] = {
    "test_time_optimal.py": {"test_a_timed_sample_keeps_every_axis_within_its_limits_and_ends_at_rest",
                             "test_with_the_jerk_limit_the_straight_move_takes_the_closed_form_double_s",
                             "test_the_one_solve_is_held_a_stretch_at_a_time_not_the_program",
                             "test_the_pieces_give_the_joints_the_whole_program_in_one_piece_gives",
                             "test_the_time_law_left_out_is_the_dialects_default_and_a_named_one_stands"},
    "test_receding_window.py": {"test_a_program_that_never_rests_is_held_a_window_at_a_time"},
    "test_time_law_optimal.py": {"test_a_straight_move_along_the_rail_takes_the_closed_form_trapezoid",
                                 "test_the_untampered_optimal_program_passes_verify",
                                 "test_a_block_whose_f_word_is_raised_fails_verify_naming_its_line",
                                 "test_every_f_word_raised_fails_the_least_time_as_well",
                                 "test_an_optimal_law_of_an_unknown_format_is_refused",
                                 "test_the_time_law_from_a_run_file_and_the_s_curve_its_jerk_limit",
                                 "test_the_wing_with_the_jerk_limit_passes_verify_with_the_jerks",
                                 "test_every_sample_converts_under_the_optimal_law_and_passes_verify",
                                 "test_a_program_verify_rejects_fails_convert_as_well"},
    "test_allow_limits.py": {"test_verify_checks_an_allow_limits_program_against_the_plan_convert_made"},
    "test_apt.py": {"test_convert_and_verify_an_apt_program"},
    "test_feed_plan_neighbours.py": {"test_the_free_spin_ring_under_auto_converts_within_every_acceleration"},
    "test_time_optimal_differences.py": {"test_kukacnc_cell_under_auto_runs_the_optimal_law_within_its_accelerations"},
    "test_program_stops.py": {"test_every_axis_and_the_tool_rest_at_an_m0",
                              "test_verify_fails_a_program_whose_rail_moves_through_the_stop",
                              "test_krl_halts_between_spline_blocks_at_an_m0",
                              "test_an_apt_stop_converts_to_a_rest_and_its_word"},
    "test_batch.py": {
        "test_batch_converts_the_good_ones_and_reports_the_broken_one",
        "test_batch_status_and_html_beside_each_report_as_convert_writes_them",
        "test_batch_takes_apt_and_cl_files",
        "test_twin_stems_get_their_own_reports_and_upper_case_suffixes_count",
    },
    "test_chain.py": {
        "test_compiled_loop_equals_the_reference_loop",
        "test_compiled_loop_equals_the_reference_with_weights",
    },
    "test_clik.py": {"test_rotvec_fine_at_b90_rpy_not"},
    "test_clsf.py": {"test_the_nx_sample_converts_and_verifies"},
    "test_clsf_cycles.py": {"test_cycles_times_and_gohome_convert_and_verify"},
    "test_verify_coverage_arcs.py": {"test_the_camworks_shape_converts_and_verifies"},
    "test_realworld.py": {"test_camworks_full_circles_convert_and_verify"},
    "test_collision.py": {
        "test_clearance_gradient_unmeasured_only_where_no_pair_can_be_in_the_zone",
        "test_rail_plan_keeps_the_base_off_the_crate",
        "test_refused_located_where_the_rail_cannot_help",
    },
    "test_convert.py": {
        "test_a_crash_mid_run_leaves_no_output",
        "test_a_dwell_is_one_block_that_keeps_its_time",
        "test_every_n_keeps_block_ends",
        "test_sigterm_leaves_no_temporary_file",
        "test_stdout_output_and_default_output_name",
        "test_symlinks_are_written_through_and_devices_stay_devices",
        "test_two_runs_are_byte_identical",
        "test_wing_follows_the_path_within_10_um_and_the_rail_travels",
    },
    "test_density_native.py": {
        "test_chord_test_equals_the_reference_on_random_pairs",
        "test_greedy_keeps_the_samples_the_reference_keeps",
    },
    "test_dialects.py": {"test_dense_form_merges_blocks_shorter_than_the_minimum"},
    "test_emit.py": {
        "test_every_sample_converts_to_the_legacy_writer_bytes",
        "test_feed_equals_feed_word_on_any_positive_feed",
        "test_fixed_equals_python_on_any_float",
        "test_fixed_equals_python_on_joint_sized_values",
        "test_int_fields_equal_python",
    },
    "test_fastread.py": {
        "test_altered_lines_read_as_the_per_line_reader_reads_them",
        "test_file_level_variants",
        "test_krl_targets_in_the_written_form_read_as_the_general_parse",
        "test_written_programs_read_the_same",
    },
    "test_feedlimit.py": {
        "test_a_program_within_the_limits_is_solved_once",
        "test_a_slow_wrist_holds_a_turn_back",
        "test_feed_within_limits_is_left_alone",
        "test_smooth_corners_are_slowed_for_the_joint_accelerations",
    },
    "test_frames.py": {
        "test_cli_show_and_bad_value_exit_2",
        "test_tool_override_takes_effect_on_a_machine_with_its_own_tool",
    },
    "test_free_spin.py": {"test_free_spin_converts_and_follows_position_and_tool_axis"},
    "test_fuzz_cli.py": {
        "test_check_never_crashes",
        "test_convert_never_crashes_and_leaves_nothing_on_failure",
        "test_verify_never_crashes_and_writes_no_partial_report",
        "test_batch_never_crashes_and_leaves_no_partial_outputs",
        "test_tune_never_crashes_and_writes_nothing_on_failure",
        "test_machine_export_never_crashes_and_writes_nothing_on_failure",
    },
    "test_golden.py": {"test_sample_matches_its_golden_files"},
    "test_golden_machines.py": {"test_golden_files_hold_under"},
    "test_hostile_inputs.py": {
        "test_batch_outputs_unique_for_part_nc_mpf_and_nc_nc",
        "test_concurrent_converts_onto_one_target_keep_program_and_report_paired",
    },
    "test_hostile_round3.py": {
        "test_degenerate_limits_under_the_optimal_law_are_located_errors_too",
        "test_a_closed_stdout_ends_quietly",
        "test_a_named_fifo_is_read_once_and_never_hangs",
        "test_a_program_on_a_pipe_converts_as_the_same_file_would",
        "test_a_tool_vector_program_on_a_pipe_is_scanned_from_the_same_copy",
        "test_detection_reads_at_most_the_line_limit_of_a_line",
        "test_dev_zero_is_refused_at_line_1_quickly_with_bounded_memory",
        "test_stdout_on_dev_full_is_an_error_line",
        "test_workers_end_when_their_parent_is_killed",
    },
    "test_hostile_round3_rest.py": {
        "test_a_limit_no_feed_relieves_fails_the_verdict",
        "test_apt_numbers_have_rs274s_range_limits",
        "test_batch_quiet_prints_no_table_only_the_failures",
        "test_batch_shows_each_files_warnings_and_stores_them_in_its_report",
        "test_deadband_ramps_the_rail_within_its_share_of_the_acceleration",
    },
    "test_hostile_round4.py": {
        "test_a_thousand_turn_helix_converts_and_a_sigterm_ends_it_at_once",
        "test_fixed_ramps_the_rail_from_where_a_joint_move_left_it",
        "test_offset_after_a_joint_move_names_the_gap_and_the_offset_that_has_none",
        "test_the_clearance_check_holds_only_the_open_lines",
        "test_the_folded_clearance_is_the_smallest_over_all_samples",
    },
    "test_html.py": {
        "test_a_failed_conversion_lists_the_same_poses_as_verify",
        "test_convert_page_shows_the_machine_at_the_programmed_start_and_final_pose",
        "test_missing_plotly_is_a_clear_error_exit_2_and_writes_nothing",
        "test_page_is_self_contained_and_deterministic",
        "test_page_of_a_500k_sample_program_stays_under_10_mb",
    },
    "test_input_options_cli.py": {"test_convert_verify_batch_tune_take_the_options"},
    "test_interpolation.py": {"test_every_sample_in_krl_stays_within_the_tolerance_under_the_spline"},
    "test_krl.py": {
        "test_main_program_calls_the_modules_in_order_and_each_stays_under_the_limit",
        "test_no_segment_shorter_than_the_interpolation_cycle_where_the_tolerance_allows",
        "test_spline_blocks_end_only_where_every_axis_rests",
        "test_the_program_size_is_checked_as_a_whole",
        "test_time_blocks_add_up_and_the_rail_speed_is_an_external_axis",
    },
    "test_kukacnc.py": {"test_cs_program_equals_the_same_path_in_the_base_frame"},
    "test_layers.py": {"test_no_import_goes_up_a_layer"},
    "test_machines_e2e.py": {"test_cartesian_program_end_to_end"},
    "test_mcs_after_motion.py": {
        "test_verify_finds_the_joint_move_start_of_an_optimal_law_program_by_its_joints",
        "test_a_dwell_after_a_joint_move_away_from_the_preferred_posture_leaves_the_axes_standing",
        "test_verify_passes_and_fails_a_joint_move_run_faster",
        "test_verify_refuses_without_a_written_block_at_the_move_start",
        "test_a_dwell_while_the_null_space_moves_the_axes_is_written_as_the_blocks_it_takes",
        "test_other_dialects_convert_and_verify",
        "test_krl_joint_moves_come_to_rest_before_the_dwell",
        "test_robodk_program_ending_with_the_home_movej",
        "test_status_and_html_of_the_joint_moves",
        "test_the_joint_move_starts_from_the_written_posture_and_reaches_its_joints",
        "test_the_planned_rail_rests_where_the_joint_moves_start",
    },
    "test_native.py": {"test_a_missing_library_is_a_one_line_error_not_a_traceback",
                       "test_the_kernels_build_with_other_compilers_and_give_the_same_bits"},
    "test_benchmarks_run.py": {"test_the_benchmark_runs_and_prints_its_figure"},
    "test_source.py": {"test_a_conversion_opens_its_source_once_per_pass"},
    "test_native_signatures.py": {"test_the_compiler_accepts_every_declaration_as_a_call",
                                  "test_every_exported_kernel_is_declared_once_or_used_by_tests"},
    "test_nullspace_limits.py": {"test_kukacnc_cell_written_program_keeps_every_axis_within_its_limits"},
    "test_outputs_together.py": {
        "test_an_output_on_a_full_file_system_is_the_one_named",
        "test_an_output_on_dev_full_writes_nothing_else_and_is_named",
        "test_one_folder_named_two_ways_is_locked_once",
    },
    "test_parser.py": {
        "test_arbitrary_text_only_raises_gcode_error",
        "test_cam_like_lines_only_raise_gcode_error",
        "test_compiled_reader_across_pieces_and_runs",
        "test_compiled_reader_equals_the_lark_path",
        "test_compiled_reader_equals_the_lark_path_on_plain_programs",
        "test_fast_path_equals_lalr_path",
    },
    "test_path_kernels.py": {
        "test_compiled_scurve_samples_equal_the_numpy_evaluation",
        "test_lookahead_over_a_list_of_batches_equals_one_joined_buffer",
    },
    "test_rail_plan.py": {
        "test_compiled_corridor_is_the_numpy_reference",
        "test_a_joint_move_after_cartesian_motion_is_planned_at_rest_where_it_starts",
        "test_a_pose_at_the_stroke_end_the_margins_refuse_is_planned_with_them_relaxed",
        "test_a_pose_beyond_the_reach_from_the_stroke_end_is_refused_at_its_line",
        "test_a_long_line_along_the_rail_travels_what_the_reach_demands_once_and_at_rest_at_both_ends",
        "test_the_html_page_draws_the_corridor_and_the_rail_through_it",
        "test_the_plan_lies_in_its_corridor_and_holds_its_share_of_the_rails_acceleration",
        "test_the_rail_rests_through_a_dwell_and_at_a_stop_junction",
        "test_the_small_arm_on_its_rail_ends_the_line_at_rest",
        "test_verify_passes_the_planned_samples_with_accelerations",
        "test_the_reach_map_loaded_from_the_cache_is_the_one_built",
    },
    "test_resource_limits.py": {"test_a_20_mb_line_is_refused_with_its_line_in_flat_memory"},
    "test_robust.py": {
        "test_cases_started_from_their_cached_posture_equal_fresh_runs",
        "test_plain_gains_diverge_with_one_cycle_of_delay_robust_ones_stay_in_tolerance",
        "test_robust_criterion_recomputed_by_hand",
        "test_robust_tune_is_reproducible",
        "test_wing_with_the_defaults_writes_gains_within_the_default_bound",
    },
    "test_rs274_named.py": {"test_fast_path_agrees_with_the_grammar"},
    "test_sampling.py": {"test_moves_runs_sample_exactly_like_their_segments"},
    "test_signals.py": {
        "test_sighup_during_convert_leaves_no_temp_file",
        "test_signal_to_a_running_batch_ends_workers_and_leaves_no_temp_files",
        "test_the_sigalrm_rearm_is_cancelled_once_cleanup_begins",
    },
    "test_start_from_home.py": {"test_cli_summary_names_the_filled_words", "test_puma_seam_weld_converts_from_home"},
    "test_status.py": {
        "test_hostile_written_block_fails_at_its_line_in_verify",
        "test_status_csv_is_deterministic_and_atomic",
    },
    "test_status_memory.py": {"test_status_table_peak_memory_flat_in_program_length"},
    "test_tool_vector.py": {
        "test_exact_mode_with_spin_start_on_the_ring_verifies",
        "test_fk_trajectory_converts_within_tolerance_with_the_programmed_tool_axis",
        "test_ring_chamfer_fixed_spin_hits_a6_free_spin_converts",
        "test_spin_start_sets_the_start_spin_about_the_tool_axis",
    },
    "test_tracker_continuity.py": {"test_a_path_that_comes_back_verifies"},
    "test_tracker_native.py": {"test_compiled_kernel_equals_the_numpy_reference_on_the_samples"},
    "test_tune.py": {
        "test_budget_counts_every_simulator_run",
        "test_enormous_move_is_refused_within_seconds",
        "test_same_seed_same_gains_also_across_worker_counts",
    },
    "test_verify.py": {
        "test_bad_joint_file_is_a_clean_error",
        "test_converted_wing_passes_with_every_block_end_reached",
    },
    "test_verify_jerk_stop.py": {
        "test_a_program_cut_off_mid_motion_fails_naming_the_axis_and_the_line",
        "test_converted_samples_end_at_rest_and_report_their_jerk",
        "test_jerk_is_in_the_verdict_only_with_the_option",
    },
    "test_verify_kernels.py": {"test_verify_with_moves_runs_equals_verify_with_segments"},
    "test_verify_measure.py": {
        "test_a_tool_vector_program_with_a_quick_turn_verifies_and_a_tilted_block_fails",
        "test_blocks_far_shorter_than_the_ipo_clock_are_measured_on_their_own_segment",
        "test_blocks_shorter_than_a_coarse_ipo_clock_verify",
        "test_a_first_block_off_the_start_is_said_and_nothing_else_is_measured",
    },
    "test_verify_motion.py": {
        "test_axis_accelerations_from_the_machine_toml_are_checked",
        "test_wing_with_64_blocks_reversed_fails_speed_progress_and_timing",
    },
}
"""Tests of 0.4 s or more on the project's idle 2-core machine, or of a second or more under load (by
module, the test function's name: every parametrization)."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        module = item.path.name
        needs = BY_MODULE.get(module)
        if needs is None and "browser" in getattr(item, "fixturenames", ()):
            needs = "browser"
        if needs is not None:
            item.add_marker(getattr(pytest.mark, needs))
        name = getattr(item, "originalname", item.name)
        if needs is not None or name in SLOW.get(module, ()):
            item.add_marker(pytest.mark.slow)

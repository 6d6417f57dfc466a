"""Test tiers: markers by what a test needs and how long it takes, set here in one place.

- ``cluster``: a real Dask scheduler and workers (``tests/test_dask.py``);
- ``browser``: headless Chromium (every test that takes the ``browser`` fixture);
- ``linuxcnc``: LinuxCNC's interpreter or the shared harness that runs it;
- ``install``: a fresh interpreter or a wheel built and installed for the test;
- ``slow``: all of the above, and each test that took a second or more on the project's 2-core
  machine (``pytest --durations=0``): whole conversions of the long samples, property tests with
  many examples, subprocesses.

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
    "test_batch.py": {"test_batch_status_and_html_beside_each_report_as_convert_writes_them"},
    "test_chain.py": {"test_compiled_loop_equals_the_reference_loop"},
    "test_clik.py": {"test_rotvec_fine_at_b90_rpy_not"},
    "test_clsf.py": {"test_the_nx_sample_converts_and_verifies"},
    "test_density_native.py": {"test_chord_test_equals_the_reference_on_random_pairs",
                               "test_greedy_keeps_the_samples_the_reference_keeps"},
    "test_dialects.py": {"test_dense_form_merges_blocks_shorter_than_the_minimum"},
    "test_emit.py": {"test_every_sample_converts_to_the_legacy_writer_bytes", "test_feed_equals_feed_word_on_any_positive_feed",
                     "test_fixed_equals_python_on_any_float", "test_fixed_equals_python_on_joint_sized_values",
                     "test_int_fields_equal_python"},
    "test_fastread.py": {"test_altered_lines_read_as_the_per_line_reader_reads_them", "test_file_level_variants",
                         "test_krl_targets_in_the_written_form_read_as_the_general_parse",
                         "test_written_programs_read_the_same"},
    "test_frames.py": {"test_cli_show_and_bad_value_exit_2"},
    "test_golden_machines.py": {"test_golden_files_hold_under"},
    "test_hostile_inputs.py": {"test_concurrent_converts_onto_one_target_keep_program_and_report_paired"},
    "test_hostile_round3.py": {"test_a_closed_stdout_ends_quietly", "test_detection_reads_at_most_the_line_limit_of_a_line",
                               "test_stdout_on_dev_full_is_an_error_line", "test_workers_end_when_their_parent_is_killed"},
    "test_hostile_round3_rest.py": {"test_a_limit_no_feed_relieves_fails_the_verdict",
                                    "test_apt_numbers_have_rs274s_range_limits"},
    "test_html.py": {"test_a_failed_conversion_lists_the_same_poses_as_verify",
                     "test_missing_plotly_is_a_clear_error_exit_2_and_writes_nothing",
                     "test_page_is_self_contained_and_deterministic", "test_page_of_a_500k_sample_program_stays_under_10_mb"},
    "test_input_options_cli.py": {"test_convert_verify_batch_tune_take_the_options"},
    "test_krl.py": {"test_main_program_calls_the_modules_in_order_and_each_stays_under_the_limit",
                    "test_spline_blocks_end_only_where_every_axis_rests", "test_the_program_size_is_checked_as_a_whole"},
    "test_kukacnc.py": {"test_cs_program_equals_the_same_path_in_the_base_frame"},
    "test_machines_e2e.py": {"test_cartesian_program_end_to_end"},
    "test_mcs_after_motion.py": {"test_a_dwell_while_the_null_space_moves_the_axes_is_written_as_the_blocks_it_takes",
                                 "test_other_dialects_convert_and_verify", "test_robodk_program_ending_with_the_home_movej",
                                 "test_status_and_html_of_the_joint_moves",
                                 "test_the_joint_move_starts_from_the_written_posture_and_reaches_its_joints"},
    "test_native.py": {"test_a_missing_library_is_a_one_line_error_not_a_traceback"},
    "test_parser.py": {"test_arbitrary_text_only_raises_gcode_error", "test_cam_like_lines_only_raise_gcode_error",
                       "test_compiled_reader_across_pieces_and_runs", "test_compiled_reader_equals_the_lark_path",
                       "test_compiled_reader_equals_the_lark_path_on_plain_programs", "test_fast_path_equals_lalr_path"},
    "test_path_kernels.py": {"test_compiled_scurve_samples_equal_the_numpy_evaluation",
                             "test_lookahead_over_a_list_of_batches_equals_one_joined_buffer"},
    "test_rail_plan.py": {"test_a_long_line_along_the_rail_travels_what_the_reach_demands_once_and_at_rest_at_both_ends",
                          "test_the_plan_lies_in_its_corridor_and_holds_its_share_of_the_rails_acceleration",
                          "test_verify_passes_the_planned_samples_with_accelerations"},
    "test_resource_limits.py": {"test_a_20_mb_line_is_refused_with_its_line_in_flat_memory"},
    "test_robust.py": {"test_cases_started_from_their_cached_posture_equal_fresh_runs",
                       "test_plain_gains_diverge_with_one_cycle_of_delay_robust_ones_stay_in_tolerance",
                       "test_robust_tune_is_reproducible", "test_wing_with_the_defaults_writes_gains_within_the_default_bound"},
    "test_rs274_named.py": {"test_fast_path_agrees_with_the_grammar"},
    "test_sampling.py": {"test_moves_runs_sample_exactly_like_their_segments"},
    "test_signals.py": {"test_sighup_during_convert_leaves_no_temp_file",
                        "test_signal_to_a_running_batch_ends_workers_and_leaves_no_temp_files",
                        "test_the_sigalrm_rearm_is_cancelled_once_cleanup_begins"},
    "test_start_from_home.py": {"test_cli_summary_names_the_filled_words"},
    "test_tool_vector.py": {"test_exact_mode_with_spin_start_on_the_ring_verifies",
                            "test_fk_trajectory_converts_within_tolerance_with_the_programmed_tool_axis",
                            "test_ring_chamfer_fixed_spin_hits_a6_free_spin_converts",
                            "test_spin_start_sets_the_start_spin_about_the_tool_axis"},
    "test_tune.py": {"test_budget_counts_every_simulator_run", "test_enormous_move_is_refused_within_seconds",
                     "test_same_seed_same_gains_also_across_worker_counts"},
    "test_verify.py": {"test_bad_joint_file_is_a_clean_error"},
    "test_verify_kernels.py": {"test_verify_with_moves_runs_equals_verify_with_segments"},
    "test_verify_jerk_stop.py": {"test_a_program_cut_off_mid_motion_fails_naming_the_axis_and_the_line",
                                 "test_converted_samples_end_at_rest_and_report_their_jerk",
                                 "test_jerk_is_in_the_verdict_only_with_the_option"},
    "test_verify_motion.py": {"test_axis_accelerations_from_the_machine_toml_are_checked",
                              "test_wing_with_64_blocks_reversed_fails_speed_progress_and_timing"},
}
"""Tests of a second or more (by module, the test function's name: every parametrization)."""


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

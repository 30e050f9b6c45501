# The evaluation layer (src/fluxvla/eval): episode records, Wilson intervals, outputs and the
# report, embodiment mapping, the sharded scheduler (fork workers, crash reporting). The closed
# loop with a trained artifact is driven through the CLI by tests/interop/test_eval_closed_loop.py.
fluxvla_add_test(eval_results_test SOURCES eval_results_test.cc LIBS fluxvla::eval LABELS eval)
fluxvla_add_test(eval_closed_loop_schedule_test SOURCES closed_loop_schedule_test.cc LIBS fluxvla::eval LABELS eval)

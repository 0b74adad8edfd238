"""The one walk over ``--ros-args``: only rcl's sections count, in order, a trailing flag has no value."""

from tail_common.ros_arguments import ros_argument_values


def test_only_flags_inside_ros_args_sections_count():
    argv = ["node", "--params-file", "not_rcl.yaml",              # the program's own argument
            "--ros-args", "-r", "__ns:=/right_tail", "--params-file", "a.yaml", "-e", "/tail_rig/plant",
            "--", "--params-file", "program.yaml",                 # back to the program
            "--ros-args", "--params-file", "b.yaml", "--enclave"]  # a flag without its value
    assert ros_argument_values(argv, ("--params-file",)) == [("--params-file", "a.yaml"), ("--params-file", "b.yaml")]
    assert ros_argument_values(argv, ("--enclave", "-e")) == [("-e", "/tail_rig/plant"), ("--enclave", None)]
    assert ros_argument_values(None, ("--params-file",)) == []
    assert ros_argument_values(["node", "--params-file", "x.yaml"], ("--params-file",)) == []

"""One module per study of a command, each returning a typed record; and the C module they generate and check.

Nothing is imported here (``fjrm-cg --help`` loads no study): import the modules.
"""

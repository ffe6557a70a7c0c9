"""How a run happens: the compiled loops and simulators, the sensors, the metrics, the process pool and executors, progress.

Nothing is imported here (``fjrm-cg --help`` loads no study): import the modules.
"""

"""The peak-memory reader pasted into the tests' fresh-interpreter probes (they run as ``python -c``).

``PEAK_KB`` defines ``_peak_kb()``: the probe's own peak resident memory in kB. ``VmHWM`` is counted afresh
after ``exec``; ``ru_maxrss`` keeps the peak of the process that forked the probe, so a probe started by a large
pytest process would read the parent's figure (and a before/after difference could never fail).
"""

PEAK_KB = '''
import resource


def _peak_kb():
    try:
        with open("/proc/self/status") as status:
            return next(int(line.split()[1]) for line in status if line.startswith("VmHWM:"))
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
'''

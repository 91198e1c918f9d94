"""NumPy reference of what the passes compute (test oracle): SH lookups,
injection, propagation, cone tracing, DIR's gathers; the GPU passes are checked
against these functions. Production code imports none of it
(``tests/test_imports.py``); the definitions the renderer and the oracle share
(the SH convention and transfer matrices, the cone set, extinction and
coverage) live in ``gpu/sh.py`` and ``gpu/cones.py`` and are imported here.
"""

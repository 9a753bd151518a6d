"""Test-session settings: the periodic-trim cache lives in a temporary folder.

``mjflap fly`` caches solved hover orbits (:mod:`mjflap.flight.cache`); the
tests (and the ``mjflap`` subprocesses they start, which inherit the
environment) must neither read a user's cache nor write into it.
"""

import atexit
import os
import shutil
import tempfile

_CACHE = tempfile.mkdtemp(prefix="mjflap-test-cache-")
os.environ["MJFLAP_CACHE_DIR"] = _CACHE
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)

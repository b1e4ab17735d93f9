"""A patched pythonfmu C++ wrapper (``libpythonfmu-export.so``) for our FMUs.

pythonfmu's wrapper keeps its Python-interpreter holder in a global
``std::shared_ptr<PyState>``. At process exit the C++ static destructor frees it, then the
library's unload hook (``__attribute__((destructor))``) assigns to the freed object: a
use-after-free (upstream issue #228) that aborts ~30% of host processes once numpy is loaded
("corrupted double-linked list"; measured here: 6 of 20 plain fmpy runs). Never crashing the
host includes exiting cleanly, so ``armguard build`` ships a wrapper rebuilt from pythonfmu's
own sources (the 0.6.9 sdist, the last that ships them) with:

1. the holder heap-allocated and never destroyed (no static destructor, the unload hook
   stays valid);
2. ``setup_experiment`` called with ``(start, stop, tolerance)``, the signature of the
   pythonfmu 0.7 Python side that the FMUs embed;
3. an exception from ``exit_initialization_mode`` (bad parameters) returns ``fmi2Error``
   with the instance intact, instead of ``fmi2Fatal`` with its Python object torn down
   (which made a later ``fmi2FreeInstance`` crash the host);
4. the same for a state the adapter refuses (``fmi2SetFMUstate``) and bytes it cannot read
   (``fmi2DeSerializeFMUstate``): ``fmi2Error`` with the Python reason in the log message.

The build needs pip (for the sdist), cmake, g++ and the Python headers; it runs once and is
cached under ``~/.cache/armguard/wrapper``. If it cannot be built, the stock wrapper is used
and a warning says so.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import warnings
from pathlib import Path

SDIST = "pythonfmu==0.6.9"
PATCH_ID = "armguard-3"

__all__ = ["patched_wrapper", "patch_sources"]


def _cache() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "armguard" / "wrapper"


def patch_sources(src: Path) -> None:
    """Apply the fixes above to an extracted ``pythonfmu-export`` source tree."""
    f = src / "src" / "pythonfmu" / "PySlaveInstance.cpp"
    s = f.read_text()
    old_holder = "std::shared_ptr<PyState> pyState{};"
    if old_holder not in s:
        raise RuntimeError("unexpected wrapper source: holder not found")
    s = s.replace(old_holder, "// armguard: never destroyed, see fmu_src/wrapper.py\n"
                              "std::shared_ptr<PyState>& pyState = *new std::shared_ptr<PyState>();")
    old_setup = 'auto f = PyObject_CallMethod(pInstance_, "setup_experiment", "(d)", startTime);'
    if old_setup not in s:
        raise RuntimeError("unexpected wrapper source: setup_experiment call not found")
    s = s.replace("py_safe_run([this, startTime](PyGILState_STATE gilState) {",
                  "py_safe_run([this, startTime, stop, tolerance](PyGILState_STATE gilState) {")
    s = s.replace(old_setup,
                  "PyObject* pyStop = stop ? PyFloat_FromDouble(*stop) : (Py_INCREF(Py_None), Py_None);\n"
                  "            PyObject* pyTol = tolerance ? PyFloat_FromDouble(*tolerance) : (Py_INCREF(Py_None), Py_None);\n"
                  '            auto f = PyObject_CallMethod(pInstance_, "setup_experiment", "(dOO)", startTime, pyStop, pyTol);\n'
                  "            Py_DECREF(pyStop);\n            Py_DECREF(pyTol);")
    old_exit = ('auto f = PyObject_CallMethod(pInstance_, "exit_initialization_mode", nullptr);\n'
                '            if (f == nullptr) {\n'
                '                handle_py_exception("[exitInitializationMode] PyObject_CallMethod", gilState);\n'
                '            }')
    if old_exit not in s:
        raise RuntimeError("unexpected wrapper source: exit_initialization_mode call not found")
    s = s.replace(old_exit,
                  'auto f = PyObject_CallMethod(pInstance_, "exit_initialization_mode", nullptr);\n'
                  '            if (f == nullptr) {\n'
                  '                // armguard: bad parameters are an fmi2Error, the instance stays valid\n'
                  '                PyErr_Clear();\n'
                  '                clearLogBuffer();\n'
                  '                PyGILState_Release(gilState);\n'
                  '                throw std::runtime_error("exit_initialization_mode failed (see the log)");\n'
                  '            }')
    # 4: a refused state or unreadable bytes are the caller's bad data, not a fatal error
    helper = (
        "    // armguard: a Python exception from the caller's data: fmi2Error, instance intact\n"
        "    [[noreturn]] void throw_py_error(const std::string& what, PyGILState_STATE gilState) const\n"
        "    {\n"
        "        std::string msg = what + \": \";\n"
        "        PyObject *t = nullptr, *v = nullptr, *tb = nullptr;\n"
        "        PyErr_Fetch(&t, &v, &tb);\n"
        "        PyObject* r = v ? PyObject_Str(v) : nullptr;\n"
        "        PyObject* b = r ? PyUnicode_AsEncodedString(r, \"utf-8\", nullptr) : nullptr;\n"
        "        const char* c = b ? PyBytes_AsString(b) : nullptr;\n"
        "        msg += c ? c : \"unknown error\";\n"
        "        Py_XDECREF(b); Py_XDECREF(r); Py_XDECREF(t); Py_XDECREF(v); Py_XDECREF(tb);\n"
        "        PyErr_Clear();\n"
        "        clearLogBuffer();\n"
        "        PyGILState_Release(gilState);\n"
        "        throw std::runtime_error(msg);\n"
        "    }\n\n"
        "    void handle_py_exception(")
    if "    void handle_py_exception(" not in s:
        raise RuntimeError("unexpected wrapper source: handle_py_exception not found")
    s = s.replace("    void handle_py_exception(", helper, 1)
    for call in ('handle_py_exception("[_set_fmu_state] PyObject_CallMethod", gilState);',
                 'handle_py_exception("[DeSerializeFMUstate] PyObject_CallMethod", gilState);'):
        if call not in s:
            raise RuntimeError(f"unexpected wrapper source: {call} not found")
        s = s.replace(call, call.replace("handle_py_exception", "throw_py_error")
                      .replace(" PyObject_CallMethod", ""))
    if "#include <stdexcept>" not in s:
        s = "#include <stdexcept>\n" + s
    f.write_text(s)


def _build(out: Path) -> Path:
    with tempfile.TemporaryDirectory(prefix="armguard_wrapper_") as t:
        tmp = Path(t)
        subprocess.run([sys.executable, "-m", "pip", "download", "-q", SDIST, "--no-binary", ":all:",
                        "--no-deps", "-d", str(tmp)], check=True, capture_output=True)
        sdist = next(tmp.glob("pythonfmu-*.tar.gz"))
        with tarfile.open(sdist) as tf:
            tf.extractall(tmp, filter="data")
        src = next(tmp.glob("pythonfmu-*/pythonfmu/pythonfmu-export"))
        patch_sources(src)
        build = tmp / "build"
        import sysconfig
        # A venv's interpreter hides the headers from CMake's FindPython: name them.
        py = [f"-DPython3_ROOT_DIR={sys.base_prefix}",
              f"-DPython3_INCLUDE_DIR={sysconfig.get_paths()['include']}"]
        subprocess.run(["cmake", "-S", str(src), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release", *py],
                       check=True, capture_output=True)
        subprocess.run(["cmake", "--build", str(build), "--config", "Release", "-j", "2"],
                       check=True, capture_output=True)
        lib = next(src.parent.glob("resources/binaries/linux64/libpythonfmu-export.so"))
        out.mkdir(parents=True, exist_ok=True)
        dest = out / "libpythonfmu-export.so"
        shutil.copy2(lib, dest)
        return dest


def patched_wrapper() -> Path | None:
    """Path of the patched wrapper for this Python (built once, cached), or None."""
    if not sys.platform.startswith("linux"):
        return None
    key = hashlib.sha256(f"{SDIST}|{PATCH_ID}|{sys.version}|{sys.executable}".encode()).hexdigest()[:16]
    out = _cache() / key
    lib = out / "libpythonfmu-export.so"
    if lib.exists():
        return lib
    try:
        return _build(out)
    except Exception as e:  # noqa: BLE001 - fall back to the stock wrapper, loudly
        detail = getattr(e, "stderr", b"") or b""
        warnings.warn(f"could not build the patched pythonfmu wrapper ({e}; "
                      f"{detail.decode(errors='replace')[-300:]}); using the stock one, whose "
                      "exit path can abort host processes (pythonfmu #228)")
        return None

/* skingim MeshLab plugin: a minimal bridge to the Python interpreter.
 *
 * The filters themselves live in the Python package (skingim.filters); the plugin only forwards calls.
 * libpython is not linked: the C API is resolved at run time with dlsym, from the host process when
 * it already runs Python (pymeshlab), otherwise from a libpython that the bridge dlopens and
 * initializes itself (the MeshLab GUI). Environment variables for the second case:
 *   SKINGIM_LIBPYTHON   path of libpython3.X.so to load (default: the one of SKINGIM_VENV's interpreter,
 *                       then libpython3.11.so.1.0 from the linker path)
 *   SKINGIM_VENV        a virtual environment where skingim is installed (its site-packages are added;
 *                       default: the one of the Python the plugin was built with, if it still exists)
 *   SKINGIM_PYTHONPATH  extra folders prepended to sys.path (':'-separated)
 * No Python header is included, so there is no clash with Qt's `slots` macro.
 */
#ifndef SKINGIM_PYTHON_BRIDGE_H
#define SKINGIM_PYTHON_BRIDGE_H

#include <string>
#include <vector>

namespace skingim {

struct PyCallResult
{
	std::string text; // first item of the returned tuple (a JSON document)
	std::string blob; // second item (bytes), possibly empty
};

/* Calls skingim.filters.<function>(*args) with str arguments under the GIL. The function must return
 * a (str, bytes) tuple. Throws std::runtime_error with the Python exception text on failure. */
PyCallResult callPython(const char* function, const std::vector<std::string>& args);

} // namespace skingim

#endif

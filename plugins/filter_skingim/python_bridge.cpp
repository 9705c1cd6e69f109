/* skingim MeshLab plugin: run-time bound Python C API (see python_bridge.h). */
#include "python_bridge.h"

#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <mutex>
#include <stdexcept>

namespace skingim {
namespace {

struct PyObj; // opaque PyObject
typedef long PySsize;

// The subset of the stable C API the bridge uses, bound by name.
struct PythonApi
{
	int (*Py_IsInitialized)();
	void (*Py_InitializeEx)(int);
	void* (*PyEval_SaveThread)();
	int (*PyGILState_Ensure)();
	void (*PyGILState_Release)(int);
	int (*PyRun_SimpleString)(const char*);
	PyObj* (*PyImport_ImportModule)(const char*);
	PyObj* (*PyObject_GetAttrString)(PyObj*, const char*);
	PyObj* (*PyObject_CallObject)(PyObj*, PyObj*);
	PyObj* (*PyObject_Str)(PyObj*);
	PyObj* (*PyTuple_New)(PySsize);
	int (*PyTuple_SetItem)(PyObj*, PySsize, PyObj*);
	PyObj* (*PyTuple_GetItem)(PyObj*, PySsize);
	PySsize (*PyTuple_Size)(PyObj*);
	PyObj* (*PyUnicode_FromStringAndSize)(const char*, PySsize);
	const char* (*PyUnicode_AsUTF8AndSize)(PyObj*, PySsize*);
	int (*PyBytes_AsStringAndSize)(PyObj*, char**, PySsize*);
	void (*Py_DecRef)(PyObj*);
	PyObj* (*PyErr_Occurred)();
	void (*PyErr_Fetch)(PyObj**, PyObj**, PyObj**);
	void (*PyErr_NormalizeException)(PyObj**, PyObj**, PyObj**);
	void (*PyErr_Clear)();
};

PythonApi api;
bool apiReady = false;
bool ownInterpreter = false; // the bridge started Python itself: the host is the MeshLab GUI
std::string apiError;
std::once_flag apiOnce;

template <typename F>
bool bind(void* handle, const char* name, F& fn)
{
	fn = reinterpret_cast<F>(dlsym(handle, name));
	return fn != nullptr;
}

bool bindAll(void* h)
{
	return bind(h, "Py_IsInitialized", api.Py_IsInitialized) &&
		   bind(h, "Py_InitializeEx", api.Py_InitializeEx) &&
		   bind(h, "PyEval_SaveThread", api.PyEval_SaveThread) &&
		   bind(h, "PyGILState_Ensure", api.PyGILState_Ensure) &&
		   bind(h, "PyGILState_Release", api.PyGILState_Release) &&
		   bind(h, "PyRun_SimpleString", api.PyRun_SimpleString) &&
		   bind(h, "PyImport_ImportModule", api.PyImport_ImportModule) &&
		   bind(h, "PyObject_GetAttrString", api.PyObject_GetAttrString) &&
		   bind(h, "PyObject_CallObject", api.PyObject_CallObject) &&
		   bind(h, "PyObject_Str", api.PyObject_Str) &&
		   bind(h, "PyTuple_New", api.PyTuple_New) &&
		   bind(h, "PyTuple_SetItem", api.PyTuple_SetItem) &&
		   bind(h, "PyTuple_GetItem", api.PyTuple_GetItem) &&
		   bind(h, "PyTuple_Size", api.PyTuple_Size) &&
		   bind(h, "PyUnicode_FromStringAndSize", api.PyUnicode_FromStringAndSize) &&
		   bind(h, "PyUnicode_AsUTF8AndSize", api.PyUnicode_AsUTF8AndSize) &&
		   bind(h, "PyBytes_AsStringAndSize", api.PyBytes_AsStringAndSize) &&
		   bind(h, "Py_DecRef", api.Py_DecRef) &&
		   bind(h, "PyErr_Occurred", api.PyErr_Occurred) &&
		   bind(h, "PyErr_Fetch", api.PyErr_Fetch) &&
		   bind(h, "PyErr_NormalizeException", api.PyErr_NormalizeException) &&
		   bind(h, "PyErr_Clear", api.PyErr_Clear);
}

std::string trim(const std::string& s)
{
	const char* ws = " \t\r\n";
	size_t b = s.find_first_not_of(ws), e = s.find_last_not_of(ws);
	return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

std::string envOr(const char* name, const std::string& fallback)
{
	const char* v = std::getenv(name);
	return (v != nullptr && *v != '\0') ? std::string(v) : fallback;
}

// Python string literal of s (for the start-up snippet below).
std::string pyQuote(const std::string& s)
{
	std::string out = "'";
	for (char c : s) {
		if (c == '\\' || c == '\'')
			out += '\\';
		out += c;
	}
	return out + "'";
}

void initApi()
{
	// Inside pymeshlab the interpreter is part of the process: bind to its global symbols.
	if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") != nullptr && bindAll(RTLD_DEFAULT) &&
		api.Py_IsInitialized()) {
		apiReady = true;
		return;
	}
	// A host without Python (the MeshLab GUI): load libpython globally and start an interpreter.
	std::string venv = envOr("SKINGIM_VENV", "");
#ifdef SKINGIM_DEFAULT_VENV
	// The environment of the Python the plugin was built with, if it still exists.
	if (venv.empty() && access(SKINGIM_DEFAULT_VENV "/pyvenv.cfg", R_OK) == 0)
		venv = SKINGIM_DEFAULT_VENV;
#endif
	std::string lib = envOr("SKINGIM_LIBPYTHON", "");
	if (!venv.empty()) {
		// The venv's base interpreter: pyvenv.cfg names its bin folder ("home") and version; its
		// libpython sits in <home>/../lib and its standard library under <home>/.. (PYTHONHOME).
		std::string home, version;
		std::ifstream cfg(venv + "/pyvenv.cfg");
		for (std::string line; std::getline(cfg, line);) {
			auto eq = line.find('=');
			if (eq == std::string::npos)
				continue;
			std::string key = trim(line.substr(0, eq)), val = trim(line.substr(eq + 1));
			if (key == "home")
				home = val;
			else if (key == "version" || key == "version_info")
				version = val.substr(0, val.find('.', val.find('.') + 1));
		}
		if (!home.empty()) {
			std::string prefix = home.substr(0, home.find_last_of('/'));
			if (std::getenv("PYTHONHOME") == nullptr)
				setenv("PYTHONHOME", prefix.c_str(), 0);
			std::string candidate = prefix + "/lib/libpython" + version + ".so.1.0";
			if (lib.empty() && !version.empty() && access(candidate.c_str(), R_OK) == 0)
				lib = candidate;
			if (lib.empty() && !version.empty())
				lib = "libpython" + version + ".so.1.0";
		}
	}
	if (lib.empty())
		lib = "libpython3.11.so.1.0";
	void* h = dlopen(lib.c_str(), RTLD_NOW | RTLD_GLOBAL);
	if (h == nullptr) {
		apiError = "cannot load libpython ('" + lib + "'): " + dlerror() +
				   "; set SKINGIM_LIBPYTHON to the libpython3.X.so of the interpreter where skingim is installed";
		return;
	}
	if (!bindAll(h)) {
		apiError = "'" + lib + "' does not export the Python C API";
		return;
	}
	if (!api.Py_IsInitialized()) {
		api.Py_InitializeEx(0); // 0: leave the host's signal handlers alone
		std::string code = "import sys, site\n";
		if (!venv.empty()) {
			code += "import glob\n"
					"for _p in glob.glob(" + pyQuote(venv + "/lib/python3*/site-packages") + "):\n"
					"    site.addsitedir(_p)\n";
		}
		std::string extra = envOr("SKINGIM_PYTHONPATH", "");
		if (!extra.empty())
			code += "sys.path[:0] = [p for p in " + pyQuote(extra) + ".split(':') if p]\n";
		// Calls to _meshlab_apply in the MeshLab GUI go through a module that
		// - keeps only the filter's own parameters: MeshLab joins its global settings (names
		//   "MeshLab::...", never snake_case) to the parameters of every filter it applies;
		// - makes skingim.metrics measure with the plugin's vcglib sampler (vcg_hausdorff.h):
		//   pymeshlab cannot be imported into a process that runs the system's Qt.
		code += "import json, types\n"
				"_skingim_host = types.ModuleType('_skingim_gui_host')\n"
				"def _skingim_apply(name, request_json):\n"
				"    import skingim.filters, skingim.metrics\n"
				"    req = json.loads(request_json)\n"
				"    req['params'] = {k: v for k, v in req.get('params', {}).items() if '::' not in k}\n"
				"    skingim.metrics.use_vcg_sampler(int(req.pop('vcg_hausdorff', 0)))\n"
				"    return skingim.filters._meshlab_apply(name, json.dumps(req))\n"
				"_skingim_host._meshlab_apply = _skingim_apply\n"
				"sys.modules['_skingim_gui_host'] = _skingim_host\n";
		api.PyRun_SimpleString(code.c_str());
		ownInterpreter = true;
		api.PyEval_SaveThread(); // release the GIL; every call takes it with PyGILState_Ensure
	}
	apiReady = true;
}

// Text of the pending Python exception ("Type: message" unless it is a skingim user error).
std::string fetchError()
{
	PyObj *type = nullptr, *value = nullptr, *tb = nullptr;
	api.PyErr_Fetch(&type, &value, &tb);
	api.PyErr_NormalizeException(&type, &value, &tb);
	std::string msg = "unknown Python error";
	if (value != nullptr) {
		PyObj* s = api.PyObject_Str(value);
		if (s != nullptr) {
			PySsize n = 0;
			const char* c = api.PyUnicode_AsUTF8AndSize(s, &n);
			if (c != nullptr)
				msg.assign(c, static_cast<size_t>(n));
			api.Py_DecRef(s);
		}
	}
	if (type != nullptr) {
		PyObj* name = api.PyObject_GetAttrString(type, "__name__");
		if (name != nullptr) {
			PySsize n = 0;
			const char* c = api.PyUnicode_AsUTF8AndSize(name, &n);
			if (c != nullptr)
				msg = std::string(c, static_cast<size_t>(n)) + ": " + msg;
			api.Py_DecRef(name);
		}
	}
	api.PyErr_Clear();
	for (PyObj* o : {type, value, tb})
		if (o != nullptr)
			api.Py_DecRef(o);
	return msg;
}

struct Gil
{
	int state;
	Gil() : state(api.PyGILState_Ensure()) {}
	~Gil() { api.PyGILState_Release(state); }
};

} // namespace

PyCallResult callPython(const char* function, const std::vector<std::string>& args)
{
	std::call_once(apiOnce, initApi);
	if (!apiReady)
		throw std::runtime_error(apiError);

	Gil gil;
	std::vector<PyObj*> owned;
	auto cleanup = [&]() {
		for (PyObj* o : owned)
			if (o != nullptr)
				api.Py_DecRef(o);
	};
	auto fail = [&](const std::string& context) {
		std::string msg = api.PyErr_Occurred() != nullptr ? fetchError() : std::string("no result");
		cleanup();
		throw std::runtime_error(context + msg);
	};

	PyObj* mod = api.PyImport_ImportModule("skingim.filters");
	owned.push_back(mod);
	if (mod == nullptr)
		fail("cannot import skingim.filters (is skingim installed in this Python? see SKINGIM_VENV): ");
	if (ownInterpreter && std::strcmp(function, "_meshlab_apply") == 0) {
		PyObj* host = api.PyImport_ImportModule("_skingim_gui_host");
		owned.push_back(host);
		if (host == nullptr)
			fail("skingim's start-up in the MeshLab GUI failed: ");
		mod = host;
	}
	PyObj* fn = api.PyObject_GetAttrString(mod, function);
	owned.push_back(fn);
	if (fn == nullptr)
		fail("");
	PyObj* tuple = api.PyTuple_New(static_cast<PySsize>(args.size()));
	owned.push_back(tuple);
	for (size_t a = 0; a < args.size(); ++a) {
		PyObj* s = api.PyUnicode_FromStringAndSize(args[a].data(), static_cast<PySsize>(args[a].size()));
		if (s == nullptr)
			fail("");
		api.PyTuple_SetItem(tuple, static_cast<PySsize>(a), s); // steals s
	}
	PyObj* ret = api.PyObject_CallObject(fn, tuple);
	owned.push_back(ret);
	if (ret == nullptr)
		fail("");
	if (api.PyTuple_Size(ret) != 2) {
		api.PyErr_Clear();
		cleanup();
		throw std::runtime_error(std::string("skingim.filters.") + function + " did not return (str, bytes)");
	}
	PyCallResult out;
	PySsize n = 0;
	const char* text = api.PyUnicode_AsUTF8AndSize(api.PyTuple_GetItem(ret, 0), &n);
	if (text == nullptr)
		fail("");
	out.text.assign(text, static_cast<size_t>(n));
	char* blob = nullptr;
	if (api.PyBytes_AsStringAndSize(api.PyTuple_GetItem(ret, 1), &blob, &n) != 0)
		fail("");
	out.blob.assign(blob, static_cast<size_t>(n));
	cleanup();
	return out;
}

} // namespace skingim

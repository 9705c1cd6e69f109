# skingim MeshLab filter plugin, one file per MeshLab flavour:
#   libfilter_skingim_float.so    MESHLAB_SCALAR=float:  the stock MeshLab 2025.07
#   libfilter_skingim_double.so   MESHLAB_SCALAR=double: MeshLab 2025.07d and pymeshlab 2025.7
#
# Built out of MeshLab's own tree: compiles against the MeshLab 2025.07 sources (headers of src/common
# and src/vcglib) with the flavour's scalar and links that flavour's libmeshlab-common.so (pymeshlab's
# bundled copy for double, the one of a float MeshLab build for float), so the plugin is
# binary-compatible with its host. Use plugins/build.sh, which fetches the source and finds the libraries.
cmake_minimum_required(VERSION 3.18)
project(skingim_meshlab_plugin LANGUAGES CXX)

set(MESHLAB_SOURCE_DIR "" CACHE PATH "MeshLab 2025.07 source tree (from plugins/fetch_meshlab_source.sh)")
set(MESHLAB_COMMON_LIB "" CACHE FILEPATH "libmeshlab-common.so of the host flavour to link")
set(SKINGIM_DEFAULT_VENV "" CACHE PATH "Python environment the plugin uses in MeshLab when SKINGIM_VENV is unset")
set(MESHLAB_SCALAR "double" CACHE STRING "MeshLab scalar type of the host: float or double")
if(MESHLAB_SCALAR STREQUAL "double")
	set(_version "2025.07d")
elseif(MESHLAB_SCALAR STREQUAL "float")
	set(_version "2025.07")
else()
	message(FATAL_ERROR "MESHLAB_SCALAR must be float or double, not '${MESHLAB_SCALAR}'")
endif()
# MeshLab's plugin loader compares the scalar type and the first 6 characters of this version string.
set(MESHLAB_VERSION "${_version}")

if(NOT EXISTS "${MESHLAB_SOURCE_DIR}/src/common/plugins/interfaces/filter_plugin.h")
	message(FATAL_ERROR "MESHLAB_SOURCE_DIR='${MESHLAB_SOURCE_DIR}' is not a MeshLab source tree")
endif()
if(NOT EXISTS "${MESHLAB_COMMON_LIB}")
	message(FATAL_ERROR "MESHLAB_COMMON_LIB='${MESHLAB_COMMON_LIB}' does not exist")
endif()
get_filename_component(MESHLAB_COMMON_DIR "${MESHLAB_COMMON_LIB}" DIRECTORY)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_AUTOMOC ON)
if(NOT CMAKE_BUILD_TYPE)
	set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Qt5 5.15 REQUIRED COMPONENTS Core Gui Widgets OpenGL Xml)
find_package(Eigen3 REQUIRED NO_MODULE)

add_library(filter_skingim MODULE
	filter_skingim/filter_skingim.cpp
	filter_skingim/filter_skingim.h
	filter_skingim/python_bridge.cpp
	filter_skingim/python_bridge.h
	filter_skingim/vcg_hausdorff.cpp
	filter_skingim/vcg_hausdorff.h)

target_include_directories(filter_skingim PRIVATE
	"${MESHLAB_SOURCE_DIR}/src"
	"${MESHLAB_SOURCE_DIR}/src/vcglib")
target_compile_definitions(filter_skingim PRIVATE
	MESHLAB_VERSION=${MESHLAB_VERSION}
	MESHLAB_SCALAR=${MESHLAB_SCALAR}
	_GLIBCXX_USE_CXX11_ABI=1)
if(SKINGIM_DEFAULT_VENV)
	target_compile_definitions(filter_skingim PRIVATE SKINGIM_DEFAULT_VENV="${SKINGIM_DEFAULT_VENV}")
endif()
# Qt from the system (same 5.15 ABI as pymeshlab's bundled Qt, resolved by soname at load time);
# libmeshlab-common by full path, its dependencies found at link time through -rpath-link, and no rpath:
# the host process (pymeshlab or MeshLab) has already loaded its own copy. libpython is not linked:
# the bridge resolves the Python C API at run time (python_bridge.cpp).
target_link_libraries(filter_skingim PRIVATE
	"${MESHLAB_COMMON_LIB}"
	Qt5::Core Qt5::Gui Qt5::Widgets Qt5::OpenGL Qt5::Xml
	Eigen3::Eigen
	${CMAKE_DL_LIBS})
target_link_options(filter_skingim PRIVATE
	"-Wl,-rpath-link,${MESHLAB_COMMON_DIR}" "-Wl,--no-undefined" "-Wl,--as-needed")
set_target_properties(filter_skingim PROPERTIES
	PREFIX "lib"
	OUTPUT_NAME "filter_skingim_${MESHLAB_SCALAR}"
	SKIP_BUILD_RPATH ON
	INSTALL_RPATH ""
	CXX_VISIBILITY_PRESET hidden)

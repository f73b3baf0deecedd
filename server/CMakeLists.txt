# maglev_server: the lab server library (storage, auth, sessions, HTTP/WebSocket on Boost.Beast)
# and the maglev-lab command line that runs it.
find_package(Boost 1.81 REQUIRED COMPONENTS system)
find_package(SQLite3 REQUIRED)
find_package(PostgreSQL REQUIRED)   # libpq: the PostgreSQL store (postgres.cpp)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
pkg_check_modules(MATIO REQUIRED IMPORTED_TARGET GLOBAL matio)   # MAT files of runs (trace_mat.cpp); GLOBAL: the tests read them
find_package(Threads REQUIRED)
find_package(OpenSSL 3 REQUIRED)   # RS256 and RSA keys of LTI 1.3 (jwt.cpp), HTTPS to the platforms

file(GLOB MAGLEV_SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lib/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/lib/routes/*.cpp)
add_library(maglev_server STATIC ${MAGLEV_SERVER_SOURCES})
target_include_directories(maglev_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                           PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/lib)
target_link_libraries(maglev_server PUBLIC maglev_sim maglev_rig maglev_control_config maglev_grading nlohmann_json::nlohmann_json
                      Boost::system Threads::Threads SQLite::SQLite3 PostgreSQL::PostgreSQL PkgConfig::SODIUM OpenSSL::SSL OpenSSL::Crypto
                      PRIVATE PkgConfig::MATIO maglev_warnings)

file(GLOB MAGLEV_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_executable(maglev-lab ${MAGLEV_CLI_SOURCES})
# `maglev-lab replicate` finds examples/ in the source tree; only its own file gets the path, so
# that the other objects stay the same in every clone (ccache, see tests/support/test_paths.h).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/replicate_command.cpp PROPERTIES
                            COMPILE_DEFINITIONS MAGLEV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(maglev-lab PRIVATE maglev_server maglev_sim maglev_control_config maglev_warnings)

# The OpenAPI document is compiled in, so the served document is the one the tests check.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json MAGLEV_OPENAPI_TEXT)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/openapi.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/openapi.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json)
target_sources(maglev_server PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/openapi.cpp)

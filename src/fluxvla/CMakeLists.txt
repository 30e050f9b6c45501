# One library per layer; dependencies point down only (DESIGN.md section 3).
add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(data)
add_subdirectory(runtime)
add_subdirectory(train)

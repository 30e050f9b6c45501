# One library per layer; dependencies point down only (DESIGN.md section 3).
add_subdirectory(core)

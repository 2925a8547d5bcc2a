# One folder per pipeline stage; lower layers first.
add_subdirectory(testing)
add_subdirectory(util)
add_subdirectory(scene)
add_subdirectory(io)
add_subdirectory(gt)
add_subdirectory(eval)
add_subdirectory(synth)
add_subdirectory(cli)

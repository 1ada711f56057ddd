"""Running a node graph: the graph as data, the runner that starts, watches and stops it, the loss rule."""

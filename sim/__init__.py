"""The world: map files, the grid, the Pioneer and its sonars, and the engines that move it."""

# Tests of this folder render in the same process that later trains a policy: load triton before the first
# MuJoCo EGL context (importing it afterwards segfaults; see r900ssl.sim.gl).
from r900ssl.sim.gl import preload_triton

preload_triton()

# Importing triton (via timm / torchvision.ops) after a MuJoCo EGL context exists segfaults; tests of
# this folder render in the same process that later trains a policy, so load the torch stack first.
import timm  # noqa: F401
import torchvision.ops  # noqa: F401

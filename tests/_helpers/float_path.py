"""A perturbed floating-point path: what "another CPU" changes, on this one.

Two machines that run the same code and seeds still round differently: MKL picks its GEMM kernels by the
CPU it finds (vendor and instruction set), and ATen picks its vectorised kernels (reductions, softmax,
elementwise) by the CPU's capability. Each choice sums in another order, and a closed-loop training
amplifies the last-bit differences into another policy. Both are environment variables read when the
libraries load, so they apply to a child process:

- ``MKL_CBWR=COMPATIBLE``: MKL's conditional numerical reproducibility mode, its most portable code path;
- ``ATEN_CPU_CAPABILITY=default``: ATen's non-vectorised kernels instead of the AVX2 ones.

On this machine each changes the weights a small MLP ends 200 Adam steps with; two threads instead of
one, or ``torch.set_flush_denormal(True)``, change nothing there (its matrices are too small to split).
"""

PERTURBED_FLOAT_ENV = {"MKL_CBWR": "COMPATIBLE", "ATEN_CPU_CAPABILITY": "default"}

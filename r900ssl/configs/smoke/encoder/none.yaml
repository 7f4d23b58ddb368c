# @package _global_
# Drops the composed encoder node, so that the stand-in that follows replaces it whole (a merge cannot drop keys:
# the full-size encoder's and the recipe's settings would otherwise stay on the tiny encoder).
encoder: null  # removed here, set again by the stand-in file that includes this one

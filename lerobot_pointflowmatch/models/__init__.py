"""Network parts: the point-cloud encoder and the conditional 1D U-Net velocity field."""

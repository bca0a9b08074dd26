"""Plants shipped with rkctl; each module defines ``PLANT``."""

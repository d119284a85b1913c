"""dynmod_drake: dynamic-modularity adaptive outer loops for robots whose joint
servo loop is closed by the vendor (Wang, Ren, Cheah, Xie, Lyu, IEEE TAC 2020).
"""
__version__ = "0.1.0"

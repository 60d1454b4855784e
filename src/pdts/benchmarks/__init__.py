"""Paper benchmarks: task families, learners and evaluation protocols (sinusoid, DR, Meta-RL).

Submodules are imported explicitly (e.g. `pdts.benchmarks.sinusoid_tasks`) so that importing this
package stays cheap and does not pull in optional dependencies.
"""

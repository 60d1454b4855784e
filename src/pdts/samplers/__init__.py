"""Task samplers behind one interface (`TaskSampler`) and a name registry."""

from pdts.samplers.base import TaskSampler
from pdts.samplers.baselines import DRM, ERM, GDRM, StratifiedERM
from pdts.samplers.model_based import MPTS, PDTS, ModelBasedSampler, MPTSPlusD, MPTSPlusP
from pdts.samplers.registry import (
    MethodInfo, available_samplers, available_success_samplers, make_sampler, method_info,
    parse_variant, sampler_settings,
)
from pdts.samplers.success import DynamicSampling, MoPPS, PDTSPrompts, SuccessRateSampler

__all__ = ["DRM", "ERM", "GDRM", "MPTS", "PDTS", "DynamicSampling", "ModelBasedSampler", "MoPPS",
           "MPTSPlusD", "MPTSPlusP", "MethodInfo", "PDTSPrompts", "StratifiedERM", "SuccessRateSampler",
           "TaskSampler", "available_samplers", "available_success_samplers", "make_sampler",
           "method_info", "parse_variant", "sampler_settings"]

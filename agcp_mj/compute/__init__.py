"""FLOP counting of perception modules, computation latency and the end-to-end latency synthesis."""

from agcp_mj.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "agcp_mj.compute.flops": (
            "count_flops",
            "fusion_flops_table",
            "workload_flops",
        ),
        "agcp_mj.compute.latency": (
            "comp_latency_s",
            "data_ready_latency_s",
            "ego_flops",
            "sender_flops",
            "sender_task_latency_s",
            "switching_latency_s",
            "total_latency_s",
        ),
    },
)

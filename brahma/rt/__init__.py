"""The real-time executive: periodic tasks, timing statistics, parameter server, taps, trace.

Public API (see docs/rt.md):
    Executive, ExecutiveConfig        the periodic multi-rate executive (executive.py)
    TaskSpec, FunctionTask, OverrunPolicy   task rates and the overrun policy (task.py)
    RunResult, RunStatus, FaultInfo, TaskReport   what a run returns (result.py)
    RtSettings, RtReport, Applied     real-time settings requested / taken effect (rtsetup.py)
    Mailbox, Sample                   latest-value ports between tasks (ports.py)
    ParamServer, ParamSpec, ParameterError, ChangeRecord   tunable parameters (params.py)
    Tap, TapSet, TapRead              signal taps (taps.py)
    TaskTrace                         Chrome/Perfetto task trace (trace.py)
"""

from brahma.rt.executive import Executive, ExecutiveConfig
from brahma.rt.params import ChangeRecord, ParameterError, ParamServer, ParamSnapshot, ParamSpec
from brahma.rt.ports import LagSummary, Mailbox, Sample
from brahma.rt.result import FaultInfo, RunResult, RunStatus, TaskReport
from brahma.rt.rtsetup import Applied, RtReport, RtSettings
from brahma.rt.stats import ExecSummary, LatencySummary
from brahma.rt.taps import Tap, TapRead, TapSet
from brahma.rt.task import FunctionTask, OverrunPolicy, Task, TaskSpec
from brahma.rt.trace import TaskTrace

__all__ = [
    "Applied", "ChangeRecord", "ExecSummary", "Executive", "ExecutiveConfig", "FaultInfo",
    "FunctionTask", "LagSummary", "LatencySummary", "Mailbox", "OverrunPolicy", "ParamServer",
    "ParamSnapshot", "ParamSpec", "ParameterError", "RtReport", "RtSettings", "RunResult",
    "RunStatus", "Sample", "Tap", "TapRead", "TapSet", "Task", "TaskReport", "TaskSpec",
    "TaskTrace",
]

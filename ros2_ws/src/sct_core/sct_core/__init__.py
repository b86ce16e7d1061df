"""sct_core: the Shared Control Template engine (ROS-free library) and the sct_engine node.

Library entry points::

    from sct_core.loader import load_template
    from sct_core.engine import SctEngine, Events

    engine = SctEngine(load_template('pouring'), 'sct-shaped')
    first = engine.reset(tool_pose, {'mug_tip': mug_pose})       # -> Evaluation
    plan = engine.plan(action, tool_pose, scene)                 # -> Plan (plan.target)
    ev = engine.evaluate(measured_tool_pose, scene, Events())    # -> Evaluation

Only sct_core.engine_node (and sct_core.ros_conversions, message types) import ROS.
"""
from .engine import (CLAMPED, OK, REJECTED, Evaluation, Plan, SctEngine, StepResult,
                     default_template_for, sanitize_action)
from .geometry import Scene, pose
from .loader import TemplateError, load_template, load_template_text, template_path
from .rewards import CONDITIONS, Events, Outcome, make_reward, normalize_condition, uses_sct
from .template import (ActiveConstraint, ConstraintEffect, InputMapping, SctState, Template,
                       Transition, TransitionDistance)

__all__ = [
    'ActiveConstraint', 'CLAMPED', 'CONDITIONS', 'ConstraintEffect', 'Evaluation', 'Events',
    'InputMapping', 'OK', 'Outcome', 'Plan', 'REJECTED', 'Scene', 'SctEngine', 'SctState',
    'StepResult', 'Template', 'TemplateError', 'Transition', 'TransitionDistance',
    'default_template_for', 'load_template', 'load_template_text', 'make_reward',
    'normalize_condition', 'pose', 'sanitize_action', 'template_path', 'uses_sct',
]

"""The evaluation layer: safe, order-preserving batch evaluation on any backend."""

from qdmod.evaluation.evaluator import Evaluator
from qdmod.evaluation.safe import evaluate_safely
from qdmod.evaluation.validate import validate_evaluations

__all__ = ["Evaluator", "evaluate_safely", "validate_evaluations"]

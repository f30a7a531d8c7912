// Partially expanded task trees, task networks and explanations: the state of
// HTN plan recognition (algorithm.md §2.1).
//
// A TaskTree is a flat vector of nodes (one allocation, cheap to copy); a node
// knows its parent, its slot in the parent's chosen branch and, for an expanded
// method, which branch was chosen. Ordering constraints are read from the
// domain through (parent method, branch, slot), so nodes carry no lists.
//
// TaskNets are immutable once built and shared between explanations through
// shared_ptr<const TaskNet>: copying an explanation (or a whole belief, as the
// planner does) copies pointers, and a repair builds a new TaskNet instead of
// mutating a shared one (fixing defect B4 of the research code).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "d4gr/domain.hpp"

namespace d4gr {

using NodeIndex = std::int16_t;
inline constexpr NodeIndex no_node = -1;

struct TreeNode {
  TaskId task = 0;
  NodeIndex parent = no_node;
  NodeIndex first_child = no_node;
  NodeIndex next_sibling = no_node;
  std::int16_t slot = -1;    // index in the parent's branch subtasks
  std::int16_t branch = -1;  // expanded method: the chosen branch
  bool complete = false;
  bool ready = false;
  bool removed = false;
};

class TaskTree {
 public:
  TaskTree() = default;
  explicit TaskTree(TaskId root_task, bool complete);

  NodeIndex root() const { return root_; }
  const TreeNode& node(NodeIndex i) const { return nodes_[static_cast<std::size_t>(i)]; }
  TreeNode& node(NodeIndex i) { return nodes_[static_cast<std::size_t>(i)]; }
  std::size_t size() const { return nodes_.size(); }

  // Adds a child under `parent`, keeping children in slot order.
  NodeIndex add_child(NodeIndex parent, TaskId task, std::int16_t slot, bool ready);
  // Puts a new root above the current one (bottom-up tree building).
  void add_root_above(TaskId task, std::int16_t branch, std::int16_t old_root_slot);
  // Unlinks every descendant of `i`.
  void remove_children(NodeIndex i);

  NodeIndex find(TaskId task) const;  // first live node with this task, or no_node
  // Live nodes in depth-first pre-order, children in slot order.
  std::vector<NodeIndex> preorder() const;
  // The same walk without allocating: f(NodeIndex) for every live node.
  template <class F>
  void for_each_preorder(F&& f) const {
    NodeIndex i = root_;
    while (i != no_node) {
      f(i);
      if (node(i).first_child != no_node) {
        i = node(i).first_child;
        continue;
      }
      while (i != no_node && i != root_ && node(i).next_sibling == no_node) i = node(i).parent;
      i = (i == no_node || i == root_) ? no_node : node(i).next_sibling;
    }
  }
  std::vector<NodeIndex> leaves() const;
  int depth(NodeIndex i) const;
  // The sibling in the same branch occupying `slot`, or no_node.
  NodeIndex sibling_at(NodeIndex i, std::int16_t slot) const;

 private:
  std::vector<TreeNode> nodes_;
  NodeIndex root_ = no_node;
};

// One way to expand the ready method leaves of a task network (§2.1 "Decomposition").
struct Decomposition {
  TaskTree tree;
  double branch_factor = 1.0;
  std::vector<StepId> pending;  // ready, incomplete leaves: the steps expected next
};

struct EffectRecord {
  AttributeId attribute = 0;
  ValueId value = 0;
  StepId step = 0;  // the step that last changed the attribute to `value`
};

// The partially expanded tree of one goal inside one explanation (§2.1 TaskNet).
struct TaskNet {
  MethodId goal = 0;
  TaskTree tree;
  double expand_probability = 1.0;
  bool complete = false;
  std::vector<Decomposition> decompositions;
  std::vector<StepId> executed;       // steps executed in this goal, in order
  std::vector<EffectRecord> effects;  // effect summary of `executed`, by attribute
  // Derived from the decompositions once, since nets are shared and immutable:
  std::vector<TaskId> open_tasks;     // ready, incomplete tasks of any decomposition (sorted, §2.12)
  std::vector<StepId> pending_union;  // union of the decompositions' pending steps (sorted, §2.11)
};

using TaskNetPtr = std::shared_ptr<const TaskNet>;

struct PendingStep {
  StepId step = 0;
  double weight = 0.0;
};

// One hypothesis about what the person is doing: a forest of ongoing goals.
struct Explanation {
  double probability = 1.0;
  std::vector<TaskNetPtr> forest;
  std::vector<PendingStep> pending;  // steps this explanation expects next
  bool pending_stale = true;         // recompute `pending` at the end of the step
  std::uint64_t ongoing = 0;         // bit g: goal domain.goals[g] is ongoing
  std::uint64_t finished = 0;        // bit g: goal domain.goals[g] was completed (reported, never asked about)
};

}  // namespace d4gr

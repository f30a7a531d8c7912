#include "d4gr/task_tree.hpp"

namespace d4gr {

TaskTree::TaskTree(TaskId root_task, bool complete) {
  TreeNode n;
  n.task = root_task;
  n.complete = complete;
  n.ready = true;
  nodes_.push_back(n);
  root_ = 0;
}

NodeIndex TaskTree::add_child(NodeIndex parent, TaskId task, std::int16_t slot, bool ready) {
  TreeNode n;
  n.task = task;
  n.parent = parent;
  n.slot = slot;
  n.ready = ready;
  const auto index = static_cast<NodeIndex>(nodes_.size());
  nodes_.push_back(n);
  // Insert in slot order.
  TreeNode& p = node(parent);
  if (p.first_child == no_node || node(p.first_child).slot > slot) {
    nodes_.back().next_sibling = p.first_child;
    node(parent).first_child = index;
    return index;
  }
  NodeIndex c = p.first_child;
  while (node(c).next_sibling != no_node && node(node(c).next_sibling).slot < slot) c = node(c).next_sibling;
  nodes_.back().next_sibling = node(c).next_sibling;
  node(c).next_sibling = index;
  return index;
}

void TaskTree::add_root_above(TaskId task, std::int16_t branch, std::int16_t old_root_slot) {
  TreeNode n;
  n.task = task;
  n.branch = branch;
  n.ready = true;
  n.first_child = root_;
  const auto index = static_cast<NodeIndex>(nodes_.size());
  nodes_.push_back(n);
  node(root_).parent = index;
  node(root_).slot = old_root_slot;
  node(root_).next_sibling = no_node;
  root_ = index;
}

void TaskTree::remove_children(NodeIndex i) {
  std::vector<NodeIndex> stack;
  for (NodeIndex c = node(i).first_child; c != no_node; c = node(c).next_sibling) stack.push_back(c);
  while (!stack.empty()) {
    const NodeIndex c = stack.back();
    stack.pop_back();
    node(c).removed = true;
    for (NodeIndex g = node(c).first_child; g != no_node; g = node(g).next_sibling) stack.push_back(g);
  }
  node(i).first_child = no_node;
}

NodeIndex TaskTree::find(TaskId task) const {
  NodeIndex found = no_node;
  for_each_preorder([&](NodeIndex i) {
    if (found == no_node && node(i).task == task) found = i;
  });
  return found;
}

std::vector<NodeIndex> TaskTree::preorder() const {
  std::vector<NodeIndex> out;
  out.reserve(nodes_.size());
  for_each_preorder([&](NodeIndex i) { out.push_back(i); });
  return out;
}

std::vector<NodeIndex> TaskTree::leaves() const {
  std::vector<NodeIndex> out;
  for_each_preorder([&](NodeIndex i) {
    if (node(i).first_child == no_node) out.push_back(i);
  });
  return out;
}

int TaskTree::depth(NodeIndex i) const {
  int d = 0;
  while (node(i).parent != no_node) {
    i = node(i).parent;
    ++d;
  }
  return d;
}

NodeIndex TaskTree::sibling_at(NodeIndex i, std::int16_t slot) const {
  const NodeIndex p = node(i).parent;
  if (p == no_node) return no_node;
  for (NodeIndex c = node(p).first_child; c != no_node; c = node(c).next_sibling)
    if (node(c).slot == slot) return c;
  return no_node;
}

}  // namespace d4gr

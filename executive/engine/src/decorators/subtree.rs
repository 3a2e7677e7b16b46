//! A use of a named subtree: passes its root's status through. Its ports were bound when the
//! tree was built (see the loader), so at run time it is a plain wrapper.

use crate::node::{Behavior, Ctx, Node};
use crate::status::{Halt, Status};

pub(crate) struct SubTree {
    pub(crate) root: Node,
}

impl Behavior for SubTree {
    fn tick(&mut self, ctx: &mut Ctx<'_>, _prev: Status) -> Status {
        let s = self.root.tick(ctx);
        if s.is_finished() {
            self.root.reset(ctx);
        }
        s
    }
    fn halt(&mut self, ctx: &mut Ctx<'_>) -> Halt {
        self.root.halt(ctx)
    }
    fn children(&self) -> &[Node] {
        std::slice::from_ref(&self.root)
    }
}

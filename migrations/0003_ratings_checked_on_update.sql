-- Ratings stay possible when changed, not only when stored (0002's triggers check INSERT only, so
-- `UPDATE ratings SET value = 42` was accepted): the same two rules, checked BEFORE UPDATE of
-- every column they read, with the same messages —
--   * the item is on the questionnaire of the run's campaign (ratings.run_id, ratings.item_id;
--     and what links them: runs.campaign_id, campaigns.questionnaire_id,
--     questionnaire_items.questionnaire_id);
--   * a number on a numeric scale, inside it; no number on a free-text item (ratings.item_id,
--     ratings.value; and what gives the scale: questionnaire_items.scale, scales.min_value and
--     scales.max_value).
-- The server never updates these columns: the triggers keep a raw `UPDATE` (sqlite3, a script)
-- from storing what an INSERT could not. Never edit this file once released: add a migration.

-- The rating's own columns: exactly 0002's checks on the updated row.
CREATE TRIGGER ratings_item_of_the_campaign_on_update BEFORE UPDATE OF run_id, item_id ON ratings
WHEN NOT EXISTS (
    SELECT 1 FROM runs r JOIN campaigns c ON c.id = r.campaign_id
    JOIN questionnaire_items i ON i.questionnaire_id = c.questionnaire_id
    WHERE r.id = NEW.run_id AND i.id = NEW.item_id
)
BEGIN
    SELECT RAISE(ABORT, 'rating: the item is not on the questionnaire of the run''s campaign');
END;

CREATE TRIGGER ratings_value_on_the_scale_on_update BEFORE UPDATE OF item_id, value ON ratings
WHEN EXISTS (
    SELECT 1 FROM questionnaire_items i JOIN scales s ON s.name = i.scale
    WHERE i.id = NEW.item_id AND (
        (s.min_value IS NULL AND NEW.value IS NOT NULL)
        OR (s.min_value IS NOT NULL AND (NEW.value IS NULL OR NEW.value < s.min_value OR NEW.value > s.max_value))
    )
)
BEGIN
    SELECT RAISE(ABORT, 'rating: the value is not on the item''s scale');
END;

-- What a rating's checks read in other tables: refused when a stored rating would then fail them.

-- A run moved to another campaign (its composite foreign keys refuse that too).
CREATE TRIGGER ratings_item_of_the_campaign_on_run_update BEFORE UPDATE OF campaign_id ON runs
WHEN EXISTS (
    SELECT 1 FROM ratings g
    WHERE g.run_id = NEW.id AND NOT EXISTS (
        SELECT 1 FROM campaigns c JOIN questionnaire_items i ON i.questionnaire_id = c.questionnaire_id
        WHERE c.id = NEW.campaign_id AND i.id = g.item_id
    )
)
BEGIN
    SELECT RAISE(ABORT, 'rating: the item is not on the questionnaire of the run''s campaign');
END;

-- A campaign given another questionnaire (or none).
CREATE TRIGGER ratings_item_of_the_campaign_on_campaign_update BEFORE UPDATE OF questionnaire_id ON campaigns
WHEN EXISTS (
    SELECT 1 FROM runs r JOIN ratings g ON g.run_id = r.id
    WHERE r.campaign_id = NEW.id AND NOT EXISTS (
        SELECT 1 FROM questionnaire_items i
        WHERE i.id = g.item_id AND i.questionnaire_id = NEW.questionnaire_id
    )
)
BEGIN
    SELECT RAISE(ABORT, 'rating: the item is not on the questionnaire of the run''s campaign');
END;

-- A rated item moved to another questionnaire.
CREATE TRIGGER ratings_item_of_the_campaign_on_item_update BEFORE UPDATE OF questionnaire_id ON questionnaire_items
WHEN EXISTS (
    SELECT 1 FROM ratings g JOIN runs r ON r.id = g.run_id JOIN campaigns c ON c.id = r.campaign_id
    WHERE g.item_id = NEW.id AND c.questionnaire_id IS NOT NEW.questionnaire_id
)
BEGIN
    SELECT RAISE(ABORT, 'rating: the item is not on the questionnaire of the run''s campaign');
END;

-- A rated item put on another scale.
CREATE TRIGGER ratings_value_on_the_scale_on_item_update BEFORE UPDATE OF scale ON questionnaire_items
WHEN EXISTS (
    SELECT 1 FROM ratings g JOIN scales s ON s.name = NEW.scale
    WHERE g.item_id = NEW.id AND (
        (s.min_value IS NULL AND g.value IS NOT NULL)
        OR (s.min_value IS NOT NULL AND (g.value IS NULL OR g.value < s.min_value OR g.value > s.max_value))
    )
)
BEGIN
    SELECT RAISE(ABORT, 'rating: the value is not on the item''s scale');
END;

-- A scale's bounds narrowed (or taken away) under ratings on it.
CREATE TRIGGER ratings_value_on_the_scale_on_scale_update BEFORE UPDATE OF min_value, max_value ON scales
WHEN EXISTS (
    SELECT 1 FROM questionnaire_items i JOIN ratings g ON g.item_id = i.id
    WHERE i.scale = NEW.name AND (
        (NEW.min_value IS NULL AND g.value IS NOT NULL)
        OR (NEW.min_value IS NOT NULL AND (g.value IS NULL OR g.value < NEW.min_value OR g.value > NEW.max_value))
    )
)
BEGIN
    SELECT RAISE(ABORT, 'rating: the value is not on the item''s scale');
END;
